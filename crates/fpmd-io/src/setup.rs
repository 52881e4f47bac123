//! From a validated configuration (and optionally a checkpoint) to a simulation.
//!
//! Shared by the `fpmd` command and the Python module, so that both build exactly the
//! same initial state from the same configuration and seed.

use crate::checkpoint::Checkpoint;
use crate::config::bodies::BodyShape;
use crate::config::Resolved;
use crate::generate::Generated;
use crate::initial::{FileState, InitialPlan, Provider};
use crate::polymers;
use fpmd_core::bodies::{Bodies, BodySpec, BodyState, Surface};
use fpmd_core::boundary::SimBox;
use fpmd_core::domain::Decomposition;
use fpmd_core::equilibrate::equilibrated_block;
use fpmd_core::forces::term::ExternalForces;
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::model::Model;
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::simulation::{Clock, Simulation, Snapshot};
use fpmd_core::solid::Solid;
use fpmd_core::state::initial::{InitialState, RandomPlacement};
use fpmd_core::state::Particles;
use fpmd_core::walls::{structure, Walls};
use std::sync::Arc;

/// The box of a resolved configuration.
pub fn sim_box<D: Dim>(r: &Resolved) -> SimBox<D> {
    let mut lengths = D::Vector::zero();
    for k in 0..D::D {
        lengths[k] = r.box_lengths[k];
    }
    SimBox::new(lengths, r.periodic).sheared(r.flow.shear_rate)
}

/// The external forces of a resolved configuration.
pub fn external_forces<D: Dim>(r: &Resolved) -> ExternalForces<D> {
    ExternalForces {
        per_type: r
            .flow
            .body_force
            .iter()
            .map(|f| {
                let mut v = D::Vector::zero();
                for k in 0..D::D {
                    v[k] = f[k];
                }
                v
            })
            .collect(),
        poiseuille: r.flow.poiseuille_force,
    }
}

fn with_flow<D: Dim>(mut sim: Simulation<D>, r: &Resolved, solids: Solids<D>) -> Result<Simulation<D>, String> {
    let external = external_forces::<D>(r);
    if !external.is_none() {
        sim.set_external_forces(external);
    }
    if let Some(w) = solids.walls {
        sim.set_walls(Arc::new(w));
    }
    if let Some(b) = solids.bodies {
        sim.set_bodies(Arc::new(b));
    }
    Ok(sim)
}

/// The walls and rigid bodies of a configuration, made once: the bodies' constituents
/// are tagged after the fluid and the walls' frozen particles.
pub struct Solids<D: Dim> {
    /// The walls, if any.
    pub walls: Option<Walls<D>>,
    /// The rigid bodies, if any.
    pub bodies: Option<Bodies<D>>,
}

/// [`Solids`] of `r`; an error says why equilibrating a wall's or a body's block of
/// fluid failed.
pub fn solids<D: Dim>(r: &Resolved, model: &Model) -> Result<Solids<D>, String> {
    let walls = walls::<D>(r, model)?;
    let fluid: usize = r.counts.iter().sum();
    let first_tag = (fluid + walls.as_ref().map_or(0, |w| w.frozen_total())) as u32;
    let bodies = bodies::<D>(r, model, first_tag)?;
    Ok(Solids { walls, bodies })
}

/// The rigid bodies of a resolved configuration, if it has any, at their initial
/// state, tagged from `first_tag` on. A sphere's constituents are the fluid's own
/// structure: a ball cut from an equilibrated periodic block of the most numerous
/// fluid type at the fluid's number density ([`equilibrated_block`], the
/// walls' generator, with a seed drawn from the bodies' stream), of 32 cuts at shifts
/// of the block the one with the most even density in the four layers under its
/// surface; then shifted so that their centre of mass is the configured centre.
pub fn bodies<D: Dim>(r: &Resolved, model: &Model, first_tag: u32) -> Result<Option<Bodies<D>>, String> {
    if r.bodies.is_empty() {
        return Ok(None);
    }
    let d = D::D;
    let mut lengths = [0.0; 3];
    lengths[..d].copy_from_slice(&r.box_lengths[..d]);
    let rng = Rng::new(r.settings.seed, Stream::BodyParticles);
    let n = r.model_spec.number_density;
    let fluid_type = (0..r.counts.len())
        .max_by_key(|&t| (r.counts[t], usize::MAX - t))
        .unwrap_or(0);
    let own = model.pair(fluid_type, fluid_type).cutoff;
    let edges = structure::block_lengths(lengths, r.periodic, own, d);
    let b = rng.block([u32::MAX, 1, 0, 0]);
    let block_seed = ((b[1] as u64 & 0x00ff_ffff) << 32) | b[0] as u64;
    let mut block = None;
    let mut specs = vec![];
    for (k, plan) in r.bodies.iter().enumerate() {
        let (mut points, surface) = match &plan.shape {
            BodyShape::Sphere { radius } => {
                if block.is_none() {
                    block = Some(equilibrated_block(
                        model,
                        fluid_type,
                        n,
                        edges,
                        block_seed,
                        r.settings.timestep,
                    )?);
                }
                let block = block.as_ref().unwrap();
                let centre = plan.centre;
                // Cuts at shifts of the block, each body's own (a fixed draw).
                let fills: Vec<Vec<[f64; 3]>> = (0..32u32)
                    .map(|c| {
                        let u = rng.particle_uniforms(k as u64, 1, 0, c);
                        let shift = std::array::from_fn(|a| if a < d { u[a] * edges[a] } else { 0.0 });
                        let b = structure::shifted(block, edges, shift, d);
                        structure::fill_ball(&b, edges, centre, *radius, d)
                    })
                    .collect();
                let depth = |x: [f64; 3]| radius - (0..d).map(|a| (x[a] - centre[a]).powi(2)).sum::<f64>().sqrt();
                let volume = |d1: f64, d2: f64| {
                    let (r1, r2) = ((radius - d1).max(0.0), (radius - d2).max(0.0));
                    if d == 3 {
                        4.0 / 3.0 * std::f64::consts::PI * (r1.powi(3) - r2.powi(3))
                    } else {
                        std::f64::consts::PI * (r1 * r1 - r2 * r2)
                    }
                };
                let best = structure::most_even(&fills, n, (4, own / 4.0), depth, volume);
                let mut points = fills.into_iter().nth(best).unwrap();
                if points.len() < 2 {
                    return Err(format!(
                        "bodies[{k}]: the sphere of radius {radius} holds {} constituents at the fluid's density; a \
                         body needs at least two",
                        points.len()
                    ));
                }
                for p in points.iter_mut() {
                    for c in p.iter_mut().skip(d) {
                        *c = 0.0;
                    }
                }
                (points, Surface::Sphere(*radius))
            }
            BodyShape::Points {
                offsets,
                contact_radius,
            } => (offsets.clone(), Surface::Balls(*contact_radius)),
        };
        // The centre of mass at the configured centre (one type: equal masses).
        let mut mean = [0.0; 3];
        for p in &points {
            for a in 0..d {
                mean[a] += p[a] / points.len() as f64;
            }
        }
        for p in points.iter_mut() {
            for a in 0..d {
                p[a] += plan.centre[a] - mean[a];
            }
        }
        specs.push(BodySpec {
            constituents: points,
            surface,
            type_index: plan.type_index,
            velocity: plan.velocity,
            angular_velocity: plan.angular_velocity,
            fixed: plan.fixed,
        });
    }
    Ok(Some(Bodies::new(
        specs,
        model,
        (lengths, r.periodic),
        r.walls.iter().map(|w| w.shape).collect(),
        first_tag,
        r.body_repulsion,
        r.settings.timestep,
    )))
}

/// The walls of a resolved configuration, if it has any: their frozen particles
/// tagged after the fluid's. An error says why equilibrating their frozen particles
/// failed.
pub fn walls<D: Dim>(r: &Resolved, model: &Model) -> Result<Option<Walls<D>>, String> {
    if r.walls.is_empty() {
        return Ok(None);
    }
    let mut lengths = [0.0; 3];
    lengths[..D::D].copy_from_slice(&r.box_lengths[..D::D]);
    let n: usize = r.counts.iter().sum();
    let (density, dt) = (r.model_spec.number_density, r.settings.timestep);
    let equilibrate = |fluid_type, edges, seed| equilibrated_block(model, fluid_type, density, edges, seed, dt);
    Walls::new(
        r.walls.clone(),
        model,
        lengths,
        r.periodic,
        density,
        n as u32,
        (r.settings.seed, dt),
        &equilibrate,
    )
    .map(Some)
}

/// Walls and a start: a random start inside a pipe has the particles that fell
/// outside it drawn again inside (each from its own fixed draws); a state read
/// from a file may have no particle inside a wall.
fn place_outside_solids<D: Dim>(r: &Resolved, solids: &Solids<D>, particles: &mut Particles<D>) -> Result<(), String> {
    if r.walls.is_empty() && r.bodies.is_empty() {
        return Ok(());
    }
    // The walls by their shapes; the bodies where they start.
    let keeper = solids.bodies.as_ref().map(|b| Solid::<D>::keeper(b));
    let inside =
        |x: [f64; 3]| r.walls.iter().any(|s| s.shape.depth(x) > 0.0) || keeper.as_ref().is_some_and(|k| k.inside(x));
    let rng = Rng::new(r.settings.seed, Stream::WallParticles);
    for k in 0..particles.len() {
        let mut x = D::vector_xyz(particles.positions[k]);
        if !inside(x) {
            continue;
        }
        if !matches!(r.initial, InitialPlan::Random) {
            return Err(format!(
                "the initial state puts the particle of tag {} at {:?}, inside a wall or a body: start the fluid \
                 outside them",
                particles.tags[k], x
            ));
        }
        // Uniform in the box until inside the fluid (a pipe fills most of its box).
        let mut attempt = 0u8;
        while inside(x) {
            let u = rng.particle_uniforms(u64::MAX, attempt, 0, particles.tags[k]);
            for a in 0..D::D {
                x[a] = u[a] * r.box_lengths[a];
            }
            attempt = attempt.wrapping_add(1);
        }
        particles.positions[k] = D::vector_from_xyz(x);
    }
    Ok(())
}

/// Where the particles of a new run of `r` come from (`[initial]`).
pub fn initial_state<D: Dim>(r: &Resolved) -> impl InitialState<D> {
    match &r.initial {
        InitialPlan::Random => Provider::Random(RandomPlacement { seed: r.settings.seed }),
        InitialPlan::File(spec) => Provider::File(FileState {
            spec: spec.clone(),
            seed: r.settings.seed,
        }),
        InitialPlan::Generated(spec) => Provider::Generated(Generated {
            spec: spec.clone(),
            seed: r.settings.seed,
        }),
    }
}

/// A new simulation at step 0, from [`initial_state`].
pub fn fresh<D: Dim>(r: &Resolved) -> Result<Simulation<D>, String> {
    check_dimension::<D>(r)?;
    let model = Model::new(&r.model_spec).map_err(|e| e.0)?;
    let b = sim_box::<D>(r);
    let mut particles = initial_state::<D>(r).particles(&model, &b, &r.counts)?;
    let solids = solids::<D>(r, &model)?;
    place_outside_solids(r, &solids, &mut particles)?;
    if let Some(plan) = &r.polymers {
        polymers::lay_out_chains(plan, &mut particles, &b, r.settings.seed);
    }
    let bonds = polymers::bonds_term(r, &particles, &b)?;
    let mut sim = with_flow(Simulation::new(model, b, particles, r.settings), r, solids)?;
    if let Some(bonds) = bonds {
        sim.set_bonds(Arc::new(bonds));
    }
    Ok(sim)
}

/// A split run refuses bonds (every rank finds it, before any exchange).
fn refuse_bonds_split(r: &Resolved) -> Result<(), String> {
    match r.polymers {
        Some(_) => Err(polymers::NOT_SPLIT.into()),
        None => Ok(()),
    }
}

/// The bonds of `r` added to a simulation continued from a state whose forces already
/// include them: on the topology `kept` (`from`: where it was kept, for the messages)
/// where there is one, else on the one `r` makes ([`polymers::topology`]).
fn with_bonds_resumed<D: Dim>(
    mut sim: Simulation<D>,
    r: &Resolved,
    kept: Option<(polymers::Topology, &str)>,
) -> Result<Simulation<D>, String> {
    let bonds = match (kept, &r.polymers) {
        (None, _) => polymers::bonds_term(r, &sim.particles, &sim.sim_box)?,
        (Some((t, from)), Some(plan)) => Some(polymers::bonds_term_of(plan, t, from, &sim.particles, &sim.sim_box)?),
        (Some((_, from)), None) => {
            return Err(format!(
                "{from} holds bonds, but the configuration gives no [[bond_types]] for them"
            ))
        }
    };
    if let Some(bonds) = bonds {
        sim.set_bonds_from_now(Arc::new(bonds));
    }
    Ok(sim)
}

/// One rank's part of a new split run ([`fpmd_core::domain`]): rank 0 makes the
/// particles, exactly as [`fresh`] does, and the first distribution hands them out.
/// Every rank calls this together.
pub fn fresh_decomposed<D: Dim>(r: &Resolved, decomposition: Decomposition) -> Result<Simulation<D>, String> {
    check_dimension::<D>(r)?;
    no_bodies_split(r)?;
    refuse_bonds_split(r)?;
    let model = Model::new(&r.model_spec).map_err(|e| e.0)?;
    let b = sim_box::<D>(r);
    // Only rank 0 makes the particles (it alone reads a file); the others must hear
    // if that failed before they wait for the first distribution.
    let mut decomposition = decomposition;
    // Every rank makes the walls (the same frozen particles from the same seed).
    let solids = solids::<D>(r, &model);
    let particles = if decomposition.rank() == 0 {
        solids.as_ref().map_err(Clone::clone).and_then(|solids| {
            let mut p = initial_state::<D>(r).particles(&model, &b, &r.counts)?;
            place_outside_solids(r, solids, &mut p)?;
            Ok(p)
        })
    } else {
        solids.as_ref().map(|_| Particles::new(0)).map_err(Clone::clone)
    };
    let failed = decomposition.broadcast(vec![particles.is_err() as u8 as f64]);
    let particles = match (particles, failed.first() == Some(&1.0)) {
        (Ok(p), false) => p,
        (Err(e), _) => return Err(e),
        (Ok(_), true) => return Err("rank 0 could not make the initial state".into()),
    };
    let sim = Simulation::new_decomposed(model, b, particles, r.settings, decomposition)?;
    with_flow(sim, r, solids?)
}

/// One rank's part of a split run continued from a checkpoint (read by rank 0; the
/// others give `None`), on any number of ranks.
pub fn from_checkpoint_decomposed<D: Dim>(
    r: &Resolved,
    ck: Option<&Checkpoint>,
    step: u64,
    decomposition: Decomposition,
) -> Result<Simulation<D>, String> {
    check_dimension::<D>(r)?;
    no_bodies_split(r)?;
    refuse_bonds_split(r)?;
    let model = Model::new(&r.model_spec).map_err(|e| e.0)?;
    let mut decomposition = decomposition;
    let snap: Result<Snapshot<D>, String> = match ck {
        Some(ck) => checked_snapshot::<D>(r, &model, ck),
        None => Ok(Snapshot {
            step,
            clock: Clock::default(),
            particles: Particles::new(0),
            forces: vec![],
            torques: vec![],
        }),
    };
    // Rank 0 alone decodes the state: the others must hear if it failed, and take its
    // clock.
    let c = snap.as_ref().map(|s| s.clock).unwrap_or_default();
    let words = vec![snap.is_err() as u8 as f64, c.step as f64, c.time, c.shear_offset];
    let heard = decomposition.broadcast(words);
    let mut snap = match (snap, heard.first() == Some(&1.0)) {
        (Ok(s), false) => s,
        (Err(e), _) => return Err(e),
        (Ok(_), true) => return Err("rank 0 could not decode the checkpoint".into()),
    };
    snap.clock = Clock {
        step: heard[1] as u64,
        time: heard[2],
        shear_offset: heard[3],
    };
    let sim = Simulation::from_snapshot_decomposed(model, sim_box::<D>(r), snap, r.settings, decomposition)?;
    with_flow_resumed(sim, r)
}

/// The simulation stored in a checkpoint, continuing exactly.
pub fn from_checkpoint<D: Dim>(r: &Resolved, ck: &Checkpoint) -> Result<Simulation<D>, String> {
    check_dimension::<D>(r)?;
    let model = Model::new(&r.model_spec).map_err(|e| e.0)?;
    let snap = checked_snapshot::<D>(r, &model, ck)?;
    with_bonds_resumed(
        with_body_states(
            with_flow_resumed(Simulation::from_snapshot(model, sim_box::<D>(r), snap, r.settings), r)?,
            &ck.bodies,
        )?,
        r,
        ck.topology.clone().map(|t| (t, "the checkpoint")),
    )
}

/// The checkpoint's state, checked against its configuration.
fn checked_snapshot<D: Dim>(r: &Resolved, model: &Model, ck: &Checkpoint) -> Result<Snapshot<D>, String> {
    let snap: Snapshot<D> = ck.snapshot()?;
    let n: usize = r.counts.iter().sum();
    if snap.particles.len() != n || snap.particles.types.iter().any(|&t| t as usize >= model.ntypes()) {
        return Err("the checkpoint's particles do not match its configuration (corrupted)".into());
    }
    check_state(&snap, &sim_box::<D>(r))?;
    Ok(snap)
}

/// A checkpoint's state must be finite, and its positions inside the box along the
/// periodic axes (where a run keeps them wrapped); a state that is not names the
/// particle and what is wrong.
fn check_state<D: Dim>(snap: &Snapshot<D>, b: &SimBox<D>) -> Result<(), String> {
    let p = &snap.particles;
    let bad = |k: usize, what: &str| {
        Err(format!(
            "the checkpoint holds a non-finite {what} for the particle of tag {} (it was written by a run that \
             went wrong, or it is corrupted): it cannot be continued",
            p.tags[k]
        ))
    };
    for k in 0..p.len() {
        if !p.positions[k].is_finite() {
            return bad(k, "position");
        }
        if !p.velocities[k].is_finite() {
            return bad(k, "velocity");
        }
        if !p.spins[k].is_finite() {
            return bad(k, "spin");
        }
        if !snap.forces[k].is_finite() {
            return bad(k, "force");
        }
        if !snap.torques[k].is_finite() {
            return bad(k, "torque");
        }
        for a in 0..D::D {
            let (x, l) = (p.positions[k][a], b.lengths[a]);
            // A run wraps positions into [0, L) along a periodic axis; a little slack
            // for round-off, none for a position many box lengths away.
            if b.periodic[a] && !(-l..2.0 * l).contains(&x) {
                return Err(format!(
                    "the checkpoint puts the particle of tag {} at {x} along axis {a}, outside the periodic box \
                     [0, {l}) (corrupted): it cannot be continued",
                    p.tags[k]
                ));
            }
        }
    }
    Ok(())
}

/// A resumed run keeps the forces of its checkpoint (they carry that step's noise and
/// already include the external forces): only the forces from now on change.
fn with_flow_resumed<D: Dim>(mut sim: Simulation<D>, r: &Resolved) -> Result<Simulation<D>, String> {
    sim.set_external_forces_from_now(external_forces::<D>(r));
    let solids = solids::<D>(r, &sim.model)?;
    if let Some(w) = solids.walls {
        sim.set_walls_from_now(Arc::new(w));
    }
    if let Some(b) = solids.bodies {
        sim.set_bodies_from_now(Arc::new(b));
    }
    Ok(sim)
}

/// Put the bodies of a resumed run where its checkpoint (or the run it continues)
/// had them.
fn with_body_states<D: Dim>(sim: Simulation<D>, states: &[BodyState]) -> Result<Simulation<D>, String> {
    let have = sim.bodies().map_or(0, |b| b.len());
    if have != states.len() {
        return Err(format!(
            "the checkpoint holds the state of {} bodies, and its configuration has {have} (corrupted)",
            states.len()
        ));
    }
    if let Some(b) = sim.bodies() {
        let finite = states.iter().all(|s| {
            let mut all = s.position.iter().chain(&s.orientation).chain(&s.velocity);
            let more = s.angular_momentum.iter().chain(&s.force).chain(&s.torque);
            all.all(|x| x.is_finite()) && more.clone().all(|x| x.is_finite())
        });
        if !finite {
            return Err("the checkpoint holds a non-finite body state: it cannot be continued".into());
        }
        b.set_states(states.to_vec());
    }
    Ok(sim)
}

/// Bodies do not run split between MPI ranks (their forces and torques would be
/// summed over the ranks at every evaluation; not built). Walls do: every rank makes
/// the same frozen particles, and the walls' sums are added up over the ranks.
fn no_bodies_split(r: &Resolved) -> Result<(), String> {
    if !r.bodies.is_empty() {
        Err("[[bodies]] do not run split between MPI ranks yet: run on one rank (with threads)".into())
    } else {
        Ok(())
    }
}

fn check_dimension<D: Dim>(r: &Resolved) -> Result<(), String> {
    if r.model_spec.dimension != D::D {
        return Err(format!(
            "the configuration is {}D, not {}D",
            r.model_spec.dimension,
            D::D
        ));
    }
    Ok(())
}

/// `sim` continued from its state and step under the changed configuration `r` (a
/// new kT, model, body force): the forces are those of `r` at the state now. The
/// caller has checked that `r` keeps what cannot change mid-run (dimension, box,
/// types, particles, seed, integrator). A new time step or shear rate takes effect from
/// the time and the Lees–Edwards offset of now ([`fpmd_core::simulation::Clock`]).
pub fn continued_under<D: Dim>(r: &Resolved, sim: &Simulation<D>) -> Result<Simulation<D>, String> {
    check_dimension::<D>(r)?;
    let model = Model::new(&r.model_spec).map_err(|e| e.0)?;
    let mut snap = sim.snapshot();
    // A new time step or shear rate counts the time and the shear from here.
    if r.settings.timestep != sim.settings.timestep || sim_box::<D>(r).shear_rate != sim.sim_box.shear_rate {
        snap.clock = sim.clock_now();
    }
    let next = with_flow_resumed(Simulation::from_snapshot(model, sim_box::<D>(r), snap, r.settings), r)?;
    let states = sim.bodies().map(|b| b.states()).unwrap_or_default();
    let kept = sim
        .bonds()
        .map(|b| (polymers::Topology::of(b), "the running simulation"));
    let mut next = with_bonds_resumed(with_body_states(next, &states)?, r, kept)?;
    next.request_particle_stress(sim.particle_stress_requested());
    next.recompute_forces();
    Ok(next)
}
