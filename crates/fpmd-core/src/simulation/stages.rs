//! The operations a step is made of ([`Stages`]), on the simulation's state: the
//! drift with the wrap into the box, the kicks, the force evaluation (the sort by
//! cell, the pair loop and the other force terms), the pair sweep and the checks.
//! The integrators ([`crate::integrate`]) compose them into steps.

use super::*;
use crate::exact::ExactSum;
use crate::forces::term::{ForceTerm, TermInput};
use crate::integrate::kick::{first_not_finite, Kick};
use crate::integrate::Stages;
use crate::solid::{Crossing, Impulses};

impl<D: Dim> Simulation<D> {
    /// Sort the particles by cell (every per-particle array) and rebuild the cell
    /// list, unless the positions are unchanged since the last sort. In a split run,
    /// first hand the particles that left this rank's cells to their new owners and
    /// fetch the ghosts.
    pub(super) fn sort_by_cell(&mut self) {
        self.sort_by_cell_keeping(true);
    }

    /// [`Simulation::sort_by_cell`]; the forces and torques are reordered with the
    /// particles only if `keep_forces` (an evaluation about to overwrite them need not).
    pub(super) fn sort_by_cell_keeping(&mut self, keep_forces: bool) {
        if let Err(e) = self.try_sort_by_cell(keep_forces) {
            // Only a first distribution can fail (the rank grid is fixed after it).
            panic!("{e}");
        }
    }

    pub(super) fn try_sort_by_cell(&mut self, keep_forces: bool) -> Result<(), String> {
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
    pub(super) fn total_virial(&mut self, v: Option<ExactVirial>) -> Option<Virial> {
        let v = v?;
        Some(match self.decomposition.as_mut() {
            Some(dec) => dec.sum_virial(&v).value(),
            None => v.value(),
        })
    }

    /// Agree between the ranks of a split run on the first failure: the one one
    /// process would report, at the smallest (cell, tag) of the storage order.
    pub(super) fn agree_on_failure(&mut self, local: Option<(usize, RunError)>) -> Result<(), RunError> {
        let Some(dec) = self.decomposition.as_mut() else {
            return local.map_or(Ok(()), |(_, e)| Err(e));
        };
        // The record of a failure: the cell and tag of its particle first.
        let mine = local.map(|(i, e)| {
            let (kind, d, limit) = match e {
                RunError::NonFinite { .. } => (0.0, 0.0, 0.0),
                RunError::TooFast {
                    displacement, limit, ..
                } => (1.0, displacement, limit),
            };
            let (step, tag) = match e {
                RunError::NonFinite { step, tag } | RunError::TooFast { step, tag, .. } => (step, tag),
            };
            vec![
                self.cells.cell_holding(i) as f64,
                tag as f64,
                kind,
                d,
                limit,
                step as f64,
            ]
        });
        match dec.first_failure(mine) {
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
    pub(super) fn evaluate(&mut self, step: u64, want_virial: bool, predict: Option<f64>) {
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
        // The friction's velocities and spins: predicted, or the particles' own.
        let (velocities, spins) = if self.predicted_velocities.is_empty() {
            (&self.particles.velocities, &self.particles.spins)
        } else {
            (&self.predicted_velocities, &self.predicted_spins)
        };
        let noise = self.noise(step, 0);
        let input = ForceInput {
            model: &self.model,
            sim_box: &self.sim_box,
            cells: &self.cells,
            velocities,
            spins,
            noise,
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
        self.zero_torques =
            self.decomposition.is_none() && self.model.central() && !self.terms.iter().any(|t| t.exerts_torques());
        let mut exact = exact;
        let term_input = TermInput {
            particles: &self.particles,
            velocities,
            spins,
            noise,
            time: self.position_time,
            sim_box: &self.sim_box,
            step,
            decomposition: self.decomposition.as_ref(),
        };
        let terms = std::iter::once(&self.external as &dyn ForceTerm<D>).chain(self.terms.iter().map(|t| &**t));
        for term in terms {
            term.add(&term_input, &mut self.forces, &mut self.torques, exact.as_mut());
        }
        if want_virial && self.stress_wanted {
            for term in &self.terms {
                term.add_particle_stress(&term_input, &mut self.particle_stress);
            }
        }
        self.sum_solid_forces();
        self.virial = self.total_virial(exact);
        self.timings.forces += t1.elapsed();
    }

    /// The full pair forces and torques of the current state, in storage order:
    /// conservative, friction (with the actual velocities and spins) and noise (the
    /// current step's draw, as the velocity-Verlet integrator takes it), whatever the
    /// integrator. Under pair-split, whose friction and noise are exact updates of the
    /// velocities rather than forces, this is how to read them. The simulation's own
    /// forces, and the state, are left as they are (the particles may be re-sorted).
    pub fn pair_forces(&mut self) -> (Vec<D::Vector>, Vec<D::Spin>) {
        self.assert_settled("Simulation::pair_forces");
        self.sort_by_cell_keeping(true);
        let n = self.particles.len();
        let mut forces = vec![D::Vector::zero(); n];
        let mut torques = vec![D::Spin::zero(); n];
        let input = ForceInput {
            model: &self.model,
            sim_box: &self.sim_box,
            cells: &self.cells,
            velocities: &self.particles.velocities,
            spins: &self.particles.spins,
            noise: self.noise(self.step, 0),
            conservative_only: false,
        };
        compute_forces_exact(
            &input,
            &self.particles,
            &mut forces,
            (&mut torques, false),
            false,
            None,
            self.decomposition.as_mut(),
            Isa::detect(),
        );
        (forces, torques)
    }

    /// At a step boundary the positions are at the step's time exactly (no sum of
    /// sub-steps), so that a resumed run sees the same shear displacement.
    pub(super) fn sync_position_time(&mut self) {
        self.position_time = self.time();
        let before = self.sim_box.shear_offset;
        self.sim_box.set_shear_time(self.position_time);
        if self.sim_box.shear_offset != before {
            // The cell list carries the displacement: rebuild it (a re-sort of
            // unmoved particles leaves their order as it is).
            self.cells_current = false;
        }
    }

    /// [`Simulation::kick`], then [`Simulation::check_finite`] in the same pass over
    /// the particles (a pass over every velocity and spin fewer).
    pub(super) fn kick_checked(&mut self, h: f64) -> Result<(), RunError> {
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

    pub(super) fn predict(&mut self, h: f64) {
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

    /// The failure of the check that every number is finite, at particle `bad` if
    /// there is one, agreed between the ranks of a split run.
    pub(super) fn report_not_finite(&mut self, bad: Option<usize>) -> Result<(), RunError> {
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

    /// `r += h v`, wrapping into the box, after the kick `kick` if there is one; fails
    /// if a particle moves too far. Before those, in the same pass over the particles,
    /// the last step's closing kick `held` if there is one and the check of that
    /// step's state (of [`Simulation::kick_checked`]), whose failure comes first.
    pub(super) fn drift_pass(&mut self, held: Option<f64>, kick: Option<f64>, h: f64) -> Result<(), RunError> {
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
}

impl<D: Dim> Simulation<D> {
    /// After a drift of length `h`: every particle that ended inside a solid is
    /// bounced back by that solid's rule ([`crate::solid::Keeper::bounce`]), wrapped
    /// into the box again, and the momentum and angular momentum given to the fluid
    /// are summed per part of the solid (exactly, so that the thread count does not
    /// change them) and handed to it.
    fn bounce_pass(&mut self, h: f64) {
        let solids = self.solids.clone();
        let keepers: Vec<_> = solids.iter().map(|s| s.keeper()).collect();
        let parts: Vec<usize> = solids.iter().map(|s| s.parts()).collect();
        let sim_box = &self.sim_box;
        let (inv_mass, inv_inertia) = (&self.inv_mass, &self.inv_inertia);
        let p = &mut self.particles;
        let types = &p.types;
        let dec = self.decomposition.as_ref();
        // Per chunk: momentum and angular momentum per solid and part, the bounces
        // per solid, the particles that wrapped. In a split run a ghost is bounced as
        // its owner bounces it, and counted by its owner only.
        type Sums = Vec<Vec<([ExactSum; 3], [ExactSum; 3])>>;
        type Chunk = (Sums, Vec<u64>, Vec<(usize, [i32; 3])>);
        let passes: Vec<Chunk> = p
            .positions
            .par_chunks_mut(CHUNK)
            .zip(p.velocities.par_chunks_mut(CHUNK))
            .zip(p.spins.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, ((xs, vs), ws))| {
                let mut sums: Sums = parts.iter().map(|&n| vec![Default::default(); n]).collect();
                let mut counts = vec![0; keepers.len()];
                let mut wrapped = vec![];
                for k in 0..xs.len() {
                    let x = D::vector_xyz(xs[k]);
                    let Some(s) = keepers.iter().position(|kp| kp.inside(x)) else {
                        continue;
                    };
                    let t = types[c * CHUNK + k] as usize;
                    let crossing = Crossing {
                        position: x,
                        velocity: D::vector_xyz(vs[k]),
                        spin: D::spin_xyz(ws[k]),
                        h,
                        mass: 1.0 / inv_mass[t],
                        inverse_inertia: inv_inertia[t],
                    };
                    let Some(b) = keepers[s].bounce(&crossing) else {
                        continue;
                    };
                    if dec.is_none_or(|d| d.owns(c * CHUNK + k)) {
                        let sum = &mut sums[s][b.part];
                        for a in 0..3 {
                            sum.0[a].add(crossing.mass * (b.velocity[a] - crossing.velocity[a]));
                            sum.1[a].add(b.angular[a]);
                        }
                        counts[s] += 1;
                    }
                    xs[k] = D::vector_from_xyz(b.position);
                    vs[k] = D::vector_from_xyz(b.velocity);
                    ws[k] = D::spin_from_xyz(b.spin);
                    let mut change = [0; 3];
                    sim_box.wrap(&mut xs[k], &mut change);
                    if change != [0; 3] {
                        wrapped.push((c * CHUNK + k, change));
                    }
                }
                (sums, counts, wrapped)
            })
            .collect();
        drop(keepers);
        for (k, change) in passes.iter().flat_map(|(_, _, w)| w) {
            let image = if self.images_held {
                &mut self.sort.images[self.particles.tags[*k] as usize]
            } else {
                &mut self.particles.images[*k]
            };
            for a in 0..3 {
                image[a] += change[a];
            }
        }
        // Per solid: the bounce count, then momentum and angular momentum per part.
        let mut totals: Vec<Vec<ExactSum>> = vec![];
        for (s, &n) in parts.iter().enumerate() {
            let mut total = vec![ExactSum::default(); 1 + 6 * n];
            for (sums, counts, _) in &passes {
                total[0].add(counts[s] as f64);
                for (part, x) in sums[s].iter().enumerate() {
                    for a in 0..3 {
                        total[1 + 6 * part + a].merge(x.0[a]);
                        total[4 + 6 * part + a].merge(x.1[a]);
                    }
                }
            }
            totals.push(total);
        }
        if let Some(dec) = self.decomposition.as_mut() {
            dec.sum_exact_groups(&mut totals);
        }
        for ((solid, total), &n) in solids.iter().zip(totals).zip(&parts) {
            let value = |k: usize| total[k].value();
            solid.record_bounces(Impulses {
                momentum: (0..n)
                    .map(|part| std::array::from_fn(|a| value(1 + 6 * part + a)))
                    .collect(),
                angular: (0..n)
                    .map(|part| std::array::from_fn(|a| value(4 + 6 * part + a)))
                    .collect(),
                count: value(0) as u64,
            });
        }
    }

    /// In a split run, the solids' sums of the last evaluation added up over the
    /// ranks ([`crate::solid::Solid::force_sums`]), in one exchange.
    pub(super) fn sum_solid_forces(&mut self) {
        let Some(dec) = self.decomposition.as_mut() else {
            return;
        };
        if self.solids.is_empty() {
            return;
        }
        let mut sums: Vec<Vec<ExactSum>> = self.solids.iter().map(|s| s.force_sums()).collect();
        dec.sum_exact_groups(&mut sums);
        for (solid, totals) in self.solids.iter().zip(sums) {
            solid.set_force_sums(totals);
        }
    }
}

impl<D: Dim> Stages<D> for Simulation<D> {
    fn timestep(&self) -> f64 {
        self.settings.timestep
    }

    fn step_number(&self) -> u64 {
        self.step
    }

    fn take_held_kick(&mut self) -> Option<f64> {
        self.held_kick.take()
    }

    fn hold_kick(&mut self, h: f64) {
        self.held_kick = Some(h);
    }

    fn settle(&mut self) -> Result<(), RunError> {
        Simulation::settle(self)
    }

    fn hold_images(&mut self) {
        Simulation::hold_images(self);
    }

    fn drift(&mut self, held: Option<f64>, kick: Option<f64>, h: f64) -> Result<(), RunError> {
        let t0 = Instant::now();
        // A moving solid first: the fluid's bounces see it where it now is.
        for s in &self.solids {
            for k in held.into_iter().chain(kick) {
                s.kick(k);
            }
            s.drift(h);
        }
        let done = self.drift_pass(held, kick, h);
        if done.is_ok() && !self.solids.is_empty() {
            self.bounce_pass(h);
        }
        self.timings.integration += t0.elapsed();
        done
    }

    fn kick(&mut self, h: f64) {
        let t0 = Instant::now();
        for s in &self.solids {
            s.kick(h);
        }
        let kick = Kick::<D>::new(h, &self.inv_mass, &self.inv_inertia, &self.forces, &self.torques);
        let types = &self.particles.types;
        self.particles
            .velocities
            .par_chunks_mut(CHUNK)
            .zip(self.particles.spins.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (vs, ws))| kick.chunk(c * CHUNK, types, vs, ws));
        self.timings.integration += t0.elapsed();
    }

    fn evaluate_forces(&mut self, step: u64, want_virial: bool, predict: Option<f64>) {
        self.evaluate(step, want_virial, predict);
    }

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

    fn finish_step(&mut self) {
        self.step += 1;
        self.sync_position_time();
    }

    fn set_friction_virial(&mut self, f: Virial) {
        if let Some(v) = self.virial.as_mut() {
            v.dissipative = f.dissipative;
            v.random = f.random;
        }
    }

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
}
