//! Measurements during a run: the accumulators of `fpmd-analysis`, sampled from a
//! [`Simulation`] at the steps `[analysis]` asks for, finished into CSV tables, PNG
//! plots and the `"analysis"` block of `summary.json`.
//!
//! Sampling starts after `run.equilibration` (as the statistics of `summary.json`):
//! a measurement with `every = k` samples the steps `s > equilibration` with
//! `s mod k = 0`. Per-particle data go to the accumulators in tag order.
//!
//! * **Profile** ([`fpmd_analysis::profile`]): density, velocity, spin, temperature
//!   and, with `stress`, the flux of x-momentum across planes normal to the profile
//!   axis a, `Π_{a x}` (x is the flow direction of `[flow]`; for a = y the shear stress
//!   that a shear flow transmits, docs/model.md §6), per particle
//!   `s_i = m_i v'_{i,a} v'_{i,x} + S_i^{ax}`
//!   with `S_i = ½ Σ_j r_ij ⊗ F_ij` the particle's share of the pair virial (plus half
//!   of each of its bonds' `r_ij ⊗ F_ij` and a third of each of its angles' virial)
//!   ([`Simulation::particle_stress`], which needs the virial on the sampling step)
//!   and `v'` the peculiar velocity `v − γ̇ (y − L_y/2) x̂` under shear (docs/model.md §6),
//!   so that `Σ_i s_i = V Π_{ax}`. The stress is not symmetric in the FPM: the
//!   average `(Π_{xa} + Π_{ax})/2` is not the momentum flux.
//! * **Lees–Edwards viscosity**, whenever `flow.shear_rate = γ̇` is set (with or
//!   without `[analysis]`): `η = −⟨Π_yx⟩ / γ̇` ([`fpmd_analysis::fit`]) from the
//!   pressure tensor of the thermo rows after equilibration, and the mean
//!   antisymmetric stress `⟨(Π_xy − Π_yx)/2⟩` (zero within error where spins are free;
//!   `η_r γ̇`, the rotational viscosity times the shear rate, where spins are frozen).
//! * **Flow fits** of the `v_x(y)` profile (profile along y): under shear the straight
//!   line `v_x = γ̇_fit (y − L_y/2) + u_0`, for `flow.poiseuille_force = g` the periodic
//!   Poiseuille shape `v_x = A f(y) + c` of [`fpmd_analysis::fit`] with
//!   `η = n g / (2A)` (n the number density: every particle feels g, so the force
//!   density is n g whatever the masses). The two parameters are fitted to every
//!   sampled profile (mass-weighted least squares over the particles, i.e. infinitely
//!   thin slabs) and averaged over samples, with block-averaged errors: the error bars
//!   of the slabs are not independent (the slowest shear modes move many slabs at
//!   once), so a fit of the time-averaged profile with independent slab errors would
//!   understate the error. `χ²/dof` compares the fitted curve with the time-averaged
//!   profile and its error bars, a check of the shape.
//! * **Rigid bodies** (`analysis.bodies`): the mean-square displacement of the free
//!   bodies' centres (D from its slope) and the correlation of their axes,
//!   `C(t) = ⟨e_k(0)·e_k(t)⟩` averaged over the d body axes of every free body. The
//!   Brownian rotation of a sphere in d dimensions gives `C = exp(−(d − 1) D_r t)`: a
//!   straight line fitted to `ln C` over the same lags as the MSD (past the body's
//!   inertial time) gives `D_r` from its slope, with block errors.
//! * **Mean spin** of the particles that have spin, sampled at the thermo rows,
//!   compared under shear with half the vorticity, `ω_z = −γ̇/2`.
//! * **g(r)**, with its first peak (the largest g, refined by a parabola through the
//!   three bins around it); **velocity and spin autocorrelation** (self-diffusion
//!   `D = (1/d) ∫⟨v(0)·v(t)⟩dt`, decay times); **mean-square displacement** (D from its
//!   slope); **Green–Kubo** viscosity from the full pressure tensor of every step.
//!
//! The state of every accumulator serialises ([`Measurements::state`]) into the
//! checkpoint, and [`Measurements::restore`] continues it exactly, so a resumed run
//! writes the same tables and summary as one that never stopped.

use crate::config::{AnalysisPlan, Resolved};
use crate::summary::finite;
use fpmd_analysis::blocks::ScalarSeries;
use fpmd_analysis::correlation::{Autocorrelation, CorrelationResult, CorrelationSettings};
use fpmd_analysis::fit::{chi2_per_dof, fit_flow_sample, lees_edwards_viscosity, FlowShape};
use fpmd_analysis::green_kubo::{GreenKubo, GreenKuboResult, GreenKuboSettings, ShearComponents};
use fpmd_analysis::msd::{DiffusionFit, Msd, MsdResult};
use fpmd_analysis::plot::{correlation_plot, profile_plot, rdf_plot, Axes, Points, Reference};
use fpmd_analysis::polymer::{linear_chains, ChainResult, ChainStatics};
use fpmd_analysis::profile::{Masses, Profile, ProfileResult, ProfileSample, ProfileSettings};
use fpmd_analysis::rdf::{first_peak, Rdf, RdfResult, RdfSettings};
use fpmd_analysis::split_estimates;
use fpmd_core::bodies::rigid::matrix;
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::observe::Thermo;
use fpmd_core::simulation::Simulation;
use fpmd_core::stats::Estimate;
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::path::Path;

/// Every file the measurements may write in a run folder (a fresh run removes those of
/// an earlier one).
pub const OUTPUT_FILES: &[&str] = &[
    "profile.csv",
    "profile_velocity.png",
    "profile_density.png",
    "profile_temperature.png",
    "profile_spin.png",
    "profile_stress.png",
    "rdf.csv",
    "rdf.png",
    "vacf.csv",
    "vacf.png",
    "spin_acf.csv",
    "spin_acf.png",
    "msd.csv",
    "msd.png",
    "green_kubo.csv",
    "green_kubo.png",
    "polymer.csv",
    "polymer_bonds.csv",
    "polymer_bonds.png",
    "polymer_sizes.png",
    "polymer_ree_acf.csv",
    "polymer_ree_acf.png",
    "body_msd.csv",
    "body_msd.png",
    "body_orientation.csv",
    "body_orientation.png",
];

const AXES: [&str; 3] = ["x", "y", "z"];

/// What the measurements need to know of the run besides their own state (rebuilt
/// from the configuration on resume, never stored).
#[derive(Clone, Debug, Default)]
struct Context {
    equilibration: u64,
    shear_rate: f64,
    poiseuille_force: f64,
    /// Mass of each type.
    masses: Vec<f64>,
    /// Whether each type has spin.
    spinning: Vec<bool>,
    number_density: f64,
    timestep: f64,
    box_lengths: Vec<f64>,
    /// The linear chains, by tag (only with `analysis.polymer`).
    chains: Vec<Vec<u32>>,
    /// The indices of the bodies that move.
    free_bodies: Vec<usize>,
}

/// The accumulators of a run.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Measurements<D: Dim> {
    plan: AnalysisPlan,
    sheared: bool,
    profile: Option<Profile<D>>,
    rdf: Option<Rdf<D>>,
    vacf: Option<Autocorrelation<D::Vector>>,
    spin_acf: Option<Autocorrelation<D::Spin>>,
    msd: Option<Msd<D>>,
    green_kubo: Option<GreenKubo<D>>,
    /// `Π_yx`, the flux of x-momentum across y-planes, at the thermo rows, under shear.
    /// (Checkpoints of earlier versions hold `shear_stress`, the symmetric average, which
    /// is not read.)
    momentum_flux: Option<ScalarSeries>,
    /// `(Π_xy − Π_yx)/2` at the thermo rows, under shear.
    antisymmetric_stress: Option<ScalarSeries>,
    /// Set on resuming a checkpoint whose Lees–Edwards series was the symmetric stress:
    /// that series is dropped and sampling starts again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lees_edwards_restarted: Option<String>,
    /// The two parameters of the flow fit of each sampled profile ([`FlowShape`]).
    flow_fit: Option<Vec<ScalarSeries>>,
    /// The mean spin of the spinning particles at the thermo rows, per component.
    mean_spin: Vec<ScalarSeries>,
    /// Chain statics (absent from the checkpoints of runs without them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    polymer: Option<ChainStatics>,
    /// The end-to-end vector autocorrelation of the chains of each length.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    ree_acf: Vec<Autocorrelation<D::Vector>>,
    /// The free bodies' centres (unwrapped), and their body axes (absent from the
    /// checkpoints of runs without them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    body_msd: Option<Msd<D>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    body_axes: Option<Autocorrelation<D::Vector>>,
    #[serde(skip)]
    context: Context,
}

fn context(resolved: &Resolved, equilibration: u64) -> Context {
    let spec = &resolved.model_spec;
    Context {
        equilibration,
        shear_rate: resolved.flow.shear_rate,
        poiseuille_force: resolved.flow.poiseuille_force,
        masses: spec.types.iter().map(|t| t.mass).collect(),
        spinning: spec.types.iter().map(|t| t.inertia.is_some()).collect(),
        number_density: spec.number_density,
        timestep: resolved.settings.timestep,
        box_lengths: resolved.box_lengths.clone(),
        chains: vec![],
        free_bodies: (0..resolved.bodies.len())
            .filter(|&k| !resolved.bodies[k].fixed)
            .collect(),
    }
}

/// The linear chains of the bonds of the run, by tag, when `analysis.polymer`
/// measures them (else none), and a note on the molecules that are not linear chains.
/// The bonds are the simulation's (`bonds`), else those `resolved` makes.
fn chains_of(
    resolved: &Resolved,
    bonds: Option<&fpmd_core::forces::bonds::Bonds>,
) -> Result<(Vec<Vec<u32>>, Option<String>), String> {
    let wanted = resolved.analysis.as_ref().is_some_and(|a| a.polymer.is_some());
    let (true, Some(plan)) = (wanted, &resolved.polymers) else {
        return Ok((vec![], None));
    };
    let bonds: Vec<(u32, u32)> = match bonds {
        Some(b) => b.bonds().iter().map(|b| b.tags).collect(),
        None => crate::polymers::topology(plan, resolved)?
            .bonds
            .iter()
            .map(|b| b.tags)
            .collect(),
    };
    let n: usize = resolved.counts.iter().sum();
    let (chains, other) = linear_chains(&bonds, n);
    if chains.is_empty() {
        return Err("analysis.polymer: the bonds form no linear chain (every molecule is branched or a ring)".into());
    }
    let note = (other > 0).then(|| {
        format!("polymer: {other} bonded molecules that are not linear chains (branched, rings) are left out")
    });
    Ok((chains, note))
}

/// `values` re-ordered by tag (`index[tag]` is the storage index).
fn by_tag<T: Copy>(values: &[T], index: &[usize]) -> Vec<T> {
    index.iter().map(|&k| values[k]).collect()
}

/// Whether a run of `resolved` measures anything: with `[analysis]`, or under shear.
pub fn wanted(resolved: &Resolved) -> bool {
    resolved.analysis.is_some() || resolved.flow.shear_rate != 0.0
}

impl<D: Dim> Measurements<D> {
    /// The measurements of a run of `resolved` starting now, or `None` when it measures
    /// nothing ([`wanted`]).
    pub fn new(resolved: &Resolved, equilibration: u64, sim: &Simulation<D>) -> Result<Option<Self>, String> {
        if !wanted(resolved) {
            return Ok(None);
        }
        let sheared = resolved.flow.shear_rate != 0.0;
        let plan = resolved.analysis.clone().unwrap_or_default();
        let context = context(resolved, equilibration);
        let n = sim.particles.len();
        let dt = context.timestep;
        let fail = |e: fpmd_analysis::SettingError| format!("analysis: {e}");
        let profile = match &plan.profile {
            None => None,
            Some(p) => Some(
                Profile::new(ProfileSettings {
                    axis: p.axis,
                    nbins: p.bins,
                    stress: p.stress,
                })
                .map_err(fail)?,
            ),
        };
        let rdf = match &plan.rdf {
            None => None,
            Some(r) => Some(
                Rdf::new(
                    RdfSettings {
                        r_max: r.r_max,
                        nbins: r.bins,
                        types: r.types,
                    },
                    &sim.sim_box,
                )
                .map_err(fail)?,
            ),
        };
        let spinning = sim
            .particles
            .types
            .iter()
            .filter(|&&t| context.spinning[t as usize])
            .count();
        let (vacf, spin_acf) = match &plan.vacf {
            None => (None, None),
            Some(v) => {
                let grid = CorrelationSettings {
                    max_lag: v.max_lag,
                    origin_every: v.origin_every,
                    interval: v.every as f64 * dt,
                };
                let spin = if spinning > 0 {
                    Some(Autocorrelation::new(spinning, grid.clone()).map_err(fail)?)
                } else {
                    None
                };
                (Some(Autocorrelation::new(n, grid).map_err(fail)?), spin)
            }
        };
        let msd = match &plan.msd {
            None => None,
            Some(m) => Some(
                Msd::new(
                    n,
                    CorrelationSettings {
                        max_lag: m.grid.max_lag,
                        origin_every: m.grid.origin_every,
                        interval: m.grid.every as f64 * dt,
                    },
                )
                .map_err(fail)?,
            ),
        };
        let green_kubo = match &plan.green_kubo {
            None => None,
            Some(g) => Some(
                GreenKubo::new(GreenKuboSettings {
                    volume: sim.sim_box.volume(),
                    kt: sim.model.kt,
                    timestep: dt,
                    sample_every: 1,
                    max_lag: g.max_lag,
                    components: g.components,
                    includes_random_stress: sim.model.kt > 0.0,
                })
                .map_err(fail)?,
            ),
        };
        let (body_msd, body_axes) = match &plan.bodies {
            None => (None, None),
            Some(m) => {
                let grid = CorrelationSettings {
                    max_lag: m.grid.max_lag,
                    origin_every: m.grid.origin_every,
                    interval: m.grid.every as f64 * dt,
                };
                let free = context.free_bodies.len();
                (
                    Some(Msd::new(free, grid.clone()).map_err(fail)?),
                    Some(Autocorrelation::new(free * D::D, grid).map_err(fail)?),
                )
            }
        };
        let flow_fit = (plan.profile.as_ref().is_some_and(|p| p.axis == 1) && flow_kind(&context).is_some())
            .then(|| vec![ScalarSeries::new(), ScalarSeries::new()]);
        let mean_spin = if spinning > 0 {
            (0..D::SPIN_DOF).map(|_| ScalarSeries::new()).collect()
        } else {
            vec![]
        };
        let mut context = context;
        let (chains, _) = chains_of(resolved, sim.bonds())?;
        context.chains = chains;
        let polymer = match &plan.polymer {
            None => None,
            Some(p) => Some(ChainStatics::new(p.settings.clone(), &context.chains).map_err(fail)?),
        };
        let mut ree_acf = vec![];
        if let (Some(stats), Some(c)) = (&polymer, plan.polymer.as_ref().and_then(|p| p.acf.as_ref())) {
            for &l in stats.lengths() {
                let chains = context.chains.iter().filter(|ch| ch.len() == l).count();
                let grid = CorrelationSettings {
                    max_lag: c.max_lag,
                    origin_every: c.origin_every,
                    interval: c.every as f64 * dt,
                };
                ree_acf.push(Autocorrelation::new(chains, grid).map_err(fail)?);
            }
        }
        Ok(Some(Measurements {
            plan,
            sheared,
            profile,
            rdf,
            vacf,
            spin_acf,
            msd,
            green_kubo,
            momentum_flux: sheared.then(ScalarSeries::new),
            antisymmetric_stress: sheared.then(ScalarSeries::new),
            lees_edwards_restarted: None,
            flow_fit,
            mean_spin,
            polymer,
            ree_acf,
            body_msd,
            body_axes,
            context,
        }))
    }

    /// The measurements stored in a checkpoint ([`Measurements::state`]), continued
    /// under `resolved` (which must ask for the same measurements) for `sim`.
    pub fn restore(resolved: &Resolved, equilibration: u64, state: &str, sim: &Simulation<D>) -> Result<Self, String> {
        let mut m: Self = serde_json::from_str(state)
            .map_err(|e| format!("the checkpoint's measurement state does not decode (corrupted): {e}"))?;
        let plan = resolved.analysis.clone().unwrap_or_default();
        let sheared = resolved.flow.shear_rate != 0.0;
        if m.plan != plan || m.sheared != sheared {
            return Err(
                "the checkpoint's measurements were set up for another [analysis] or [flow] than the \
                 configuration's"
                    .into(),
            );
        }
        if sheared && (m.momentum_flux.is_none() || m.antisymmetric_stress.is_none()) {
            m.momentum_flux = Some(ScalarSeries::new());
            m.antisymmetric_stress = Some(ScalarSeries::new());
            m.lees_edwards_restarted = Some(
                "Lees–Edwards stress: the checkpoint was written by an fpmd that averaged the symmetric \
                 stress (Π_xy + Π_yx)/2; its samples were dropped and sampling of Π_yx started again \
                 at the resume"
                    .into(),
            );
        }
        m.context = context(resolved, equilibration);
        m.context.chains = chains_of(resolved, sim.bonds())?.0;
        Ok(m)
    }

    /// The state of every accumulator, as JSON, for the checkpoint.
    pub fn state(&self) -> String {
        serde_json::to_string(self).expect("the measurement state serialises")
    }

    /// Set up the simulation for the measurements (per-particle stress for the
    /// stress profile).
    pub fn prepare(&self, sim: &mut Simulation<D>) {
        if self.plan.profile.as_ref().is_some_and(|p| p.stress) {
            sim.request_particle_stress(true);
        }
    }

    /// Whether the step that ends at `step` must compute the virial
    /// (`sim.step(true)`) for the measurements.
    pub fn needs_virial(&self, step: u64) -> bool {
        if step <= self.context.equilibration {
            return false;
        }
        self.green_kubo.is_some()
            || self
                .plan
                .profile
                .as_ref()
                .is_some_and(|p| p.stress && step.is_multiple_of(p.every))
    }

    /// Whether [`Measurements::observe`] reads the state after the step that ends at
    /// `step`, besides what it takes from a thermo row (a split run gathers the state
    /// only then).
    pub fn needs_state(&self, step: u64) -> bool {
        if step <= self.context.equilibration {
            return false;
        }
        let due = |every: u64| step.is_multiple_of(every);
        self.green_kubo.is_some()
            || self.plan.profile.as_ref().is_some_and(|p| due(p.every))
            || self.plan.rdf.as_ref().is_some_and(|r| due(r.every))
            || self.plan.vacf.as_ref().is_some_and(|v| due(v.every))
            || self.plan.msd.as_ref().is_some_and(|m| due(m.grid.every))
            || self.plan.polymer.as_ref().is_some_and(|p| due(p.every))
            || self.plan.bodies.as_ref().is_some_and(|m| due(m.grid.every))
    }

    /// Sample what is due after a step. `thermo_row` is the thermo of this step when a
    /// thermo row was written (the Lees–Edwards stress and the mean spin are sampled
    /// there).
    ///
    /// # Panics
    /// If a stress profile is due and the step did not compute the per-particle stress
    /// ([`Measurements::prepare`] and [`Measurements::needs_virial`] make sure it did).
    pub fn observe(&mut self, sim: &Simulation<D>, thermo_row: Option<&Thermo>) {
        let step = sim.step;
        if step <= self.context.equilibration {
            return;
        }
        if let Some(t) = thermo_row {
            let p = &t.pressure_tensor;
            if let Some(s) = &mut self.momentum_flux {
                s.push(p[1][0]);
            }
            if let Some(s) = &mut self.antisymmetric_stress {
                s.push(0.5 * (p[0][1] - p[1][0]));
            }
            if !self.mean_spin.is_empty() {
                let p = &sim.particles;
                let mut sum = D::Spin::zero();
                let mut count = 0usize;
                for (w, &ty) in p.spins.iter().zip(&p.types) {
                    if self.context.spinning[ty as usize] {
                        sum += *w;
                        count += 1;
                    }
                }
                for (k, s) in self.mean_spin.iter_mut().enumerate() {
                    s.push(sum[k] / count as f64);
                }
            }
        }
        if let Some(gk) = &mut self.green_kubo {
            match thermo_row {
                Some(t) => gk.sample(&t.pressure_tensor),
                None => gk.sample(&sim.thermo().pressure_tensor),
            }
        }
        let due = |every: u64| step.is_multiple_of(every);
        let profile_due = self.plan.profile.as_ref().is_some_and(|p| due(p.every));
        let rdf_due = self.plan.rdf.as_ref().is_some_and(|r| due(r.every));
        let vacf_due = self.plan.vacf.as_ref().is_some_and(|v| due(v.every));
        let msd_due = self.plan.msd.as_ref().is_some_and(|m| due(m.grid.every));
        let polymer_due = self.plan.polymer.as_ref().is_some_and(|p| due(p.every));
        let bodies_due = self.plan.bodies.as_ref().is_some_and(|m| due(m.grid.every));
        if !(profile_due || rdf_due || vacf_due || msd_due || polymer_due || bodies_due) {
            return;
        }
        if bodies_due {
            self.sample_bodies(sim);
        }
        let p = &sim.particles;
        let index = p.index_by_tag();
        if polymer_due {
            if let Some(stats) = &mut self.polymer {
                let ends = stats.sample(&sim.sim_box, &by_tag(&p.positions, &index), &self.context.chains);
                let lengths = stats.lengths();
                for (acf, &l) in self.ree_acf.iter_mut().zip(lengths) {
                    let of_length: Vec<D::Vector> = ends
                        .iter()
                        .zip(&self.context.chains)
                        .filter(|(_, c)| c.len() == l)
                        .map(|(e, _)| *e)
                        .collect();
                    acf.sample(&of_length);
                }
            }
        }
        let types = by_tag(&p.types, &index);
        if profile_due {
            self.sample_profile(sim, &index, &types);
        }
        if rdf_due {
            let positions = by_tag(&p.positions, &index);
            if let Some(rdf) = &mut self.rdf {
                rdf.sample(&sim.sim_box, &positions, Some(&types));
            }
        }
        if vacf_due {
            if let Some(v) = &mut self.vacf {
                v.sample(&by_tag(&p.velocities, &index));
            }
            if let Some(w) = &mut self.spin_acf {
                let spins: Vec<D::Spin> = index
                    .iter()
                    .filter(|&&k| self.context.spinning[p.types[k] as usize])
                    .map(|&k| p.spins[k])
                    .collect();
                w.sample(&spins);
            }
        }
        if msd_due {
            if let Some(m) = &mut self.msd {
                let unwrapped: Vec<D::Vector> = index
                    .iter()
                    .map(|&k| {
                        let mut r = p.positions[k];
                        for a in 0..D::D {
                            r[a] += p.images[k][a] as f64 * sim.sim_box.lengths[a];
                        }
                        r
                    })
                    .collect();
                m.sample(&unwrapped);
            }
        }
    }

    /// The free bodies' centres and body axes (the columns of their rotation matrices).
    fn sample_bodies(&mut self, sim: &Simulation<D>) {
        let Some(bodies) = sim.bodies() else { return };
        let states = bodies.states();
        let free = &self.context.free_bodies;
        if let Some(m) = &mut self.body_msd {
            let centres: Vec<D::Vector> = free.iter().map(|&k| D::vector_from_xyz(states[k].position)).collect();
            m.sample(&centres);
        }
        if let Some(a) = &mut self.body_axes {
            let mut axes = Vec::with_capacity(free.len() * D::D);
            for &k in free {
                let r = matrix(states[k].orientation);
                for col in 0..D::D {
                    axes.push(D::vector_from_xyz([r[0][col], r[1][col], r[2][col]]));
                }
            }
            a.sample(&axes);
        }
    }

    fn sample_profile(&mut self, sim: &Simulation<D>, index: &[usize], types: &[u32]) {
        let Some(profile) = &mut self.profile else { return };
        let p = &sim.particles;
        let axis = profile.settings().axis;
        let stress: Option<Vec<f64>> = profile.settings().stress.then(|| {
            let virial = sim.particle_stress().expect(
                "a stress profile sample needs the per-particle stress of its step: call \
                 Measurements::prepare, and step(true) where Measurements::needs_virial says so",
            );
            let b = &sim.sim_box;
            let inv_m = sim.inverse_masses();
            index
                .iter()
                .map(|&k| {
                    let mut v = p.velocities[k];
                    if b.is_sheared() {
                        v[0] -= b.streaming_velocity(p.positions[k][1]);
                    }
                    let m = 1.0 / inv_m[p.types[k] as usize];
                    let s = &virial[k];
                    m * v[axis] * v[0] + s[axis][0]
                })
                .collect()
        });
        let positions = by_tag(&p.positions, index);
        let velocities = by_tag(&p.velocities, index);
        let spins = by_tag(&p.spins, index);
        let sample = ProfileSample {
            positions: &positions,
            velocities: &velocities,
            spins: &spins,
            masses: Masses::ByType {
                types,
                masses: &self.context.masses,
            },
            stress: stress.as_deref(),
        };
        profile.sample(&sim.sim_box, &sample);
        if let (Some(series), Some(kind)) = (&mut self.flow_fit, flow_kind(&self.context)) {
            let ly = sim.sim_box.lengths[1];
            let basis = |y: f64| kind.basis(y.rem_euclid(ly), ly);
            let masses = |i: usize| self.context.masses[types[i] as usize];
            if let Some(params) = fit_flow_sample(&positions, &velocities, masses, basis) {
                for (s, x) in series.iter_mut().zip(params) {
                    s.push(x);
                }
            }
        }
    }

    /// Finish every measurement: the results, ready to be written.
    pub fn report(&self) -> Report {
        let c = &self.context;
        let mut notes = vec![];
        let profile = self.profile.as_ref().filter(|p| p.samples() > 0).map(|p| p.finish());
        if self.profile.as_ref().is_some_and(|p| p.samples() == 0) {
            notes.push(self.no_samples("profile"));
        }
        let profile_axis = self.plan.profile.as_ref().map(|p| p.axis);
        let flow_fit = match (&profile, flow_kind(c)) {
            (Some(p), Some(kind)) if p.axis == 1 => self.flow_fit.as_ref().map(|series| {
                let ly = c.box_lengths[1];
                let parameters = [series[0].estimate(), series[1].estimate()];
                let viscosity = (kind == FlowShape::Poiseuille).then(|| {
                    let a = parameters[0];
                    let eta = c.number_density * c.poiseuille_force / (2.0 * a.mean);
                    Estimate {
                        mean: eta,
                        stderr: (eta * a.stderr / a.mean).abs(),
                        samples: a.samples,
                    }
                });
                let curve = |y: f64| parameters[0].mean * kind.basis(y, ly) + parameters[1].mean;
                FlowFit {
                    kind,
                    parameters,
                    viscosity,
                    chi2_per_dof: chi2_per_dof(&p.centres, &p.velocity[0], curve, 2),
                    length: ly,
                }
            }),
            (Some(_), Some(_)) => {
                notes.push(
                    "flow fit of the velocity profile: needs analysis.profile.axis = \"y\", the gradient axis".into(),
                );
                None
            }
            _ => None,
        };
        let lees_edwards = self.momentum_flux.as_ref().map(|s| {
            let flux = s.estimate();
            let rate = Estimate {
                mean: c.shear_rate,
                stderr: 0.0,
                samples: 1,
            };
            let none = Estimate {
                mean: f64::NAN,
                stderr: f64::NAN,
                samples: 0,
            };
            LeesEdwards {
                momentum_flux: flux,
                viscosity: lees_edwards_viscosity(flux, rate),
                antisymmetric_stress: self.antisymmetric_stress.as_ref().map_or(none, |a| a.estimate()),
            }
        });
        notes.extend(self.lees_edwards_restarted.clone());
        let rdf = self.rdf.as_ref().filter(|r| r.samples() > 0).map(|r| r.finish());
        if self.rdf.as_ref().is_some_and(|r| r.samples() == 0) {
            notes.push(self.no_samples("rdf"));
        }
        let vacf = self.vacf.as_ref().filter(|v| v.samples() > 0).map(|v| v.finish());
        if self.vacf.as_ref().is_some_and(|v| v.samples() == 0) {
            notes.push(self.no_samples("vacf"));
        }
        let spin_acf = self.spin_acf.as_ref().filter(|v| v.samples() > 0).map(|v| v.finish());
        let msd = self.msd.as_ref().filter(|m| m.samples() > 0).map(|m| {
            let r = m.finish();
            let lags = self.plan.msd.as_ref().and_then(|p| p.fit).map(|(a, b)| a..=b);
            let fit = r.diffusion(lags).map_err(|e| e.0);
            (r, fit)
        });
        if self.msd.as_ref().is_some_and(|m| m.samples() == 0) {
            notes.push(self.no_samples("msd"));
        }
        let green_kubo = self.green_kubo.as_ref().filter(|g| g.samples() > 0).map(|g| g.finish());
        if self.green_kubo.as_ref().is_some_and(|g| g.samples() == 0) {
            notes.push(self.no_samples("green_kubo"));
        }
        let polymer = self.polymer.as_ref().filter(|p| p.samples() > 0).map(|p| p.finish());
        let ree_acf: Vec<(usize, CorrelationResult)> = match &self.polymer {
            Some(stats) if stats.samples() > 0 => stats
                .lengths()
                .iter()
                .copied()
                .zip(self.ree_acf.iter().map(|a| a.finish()))
                .collect(),
            _ => vec![],
        };
        if self.polymer.as_ref().is_some_and(|p| p.samples() == 0) {
            notes.push(self.no_samples("polymer"));
        }
        let bodies = match (&self.body_msd, &self.body_axes) {
            (Some(m), Some(a)) if m.samples() > 0 => {
                let msd = m.finish();
                let lags = self.plan.bodies.as_ref().and_then(|p| p.fit).map(|(a, b)| a..=b);
                let fit = msd.diffusion(lags).map_err(|e| e.0);
                let axes = a.finish();
                // C = exp(−(d − 1) D_r t): D_r = −slope/(d − 1).
                let rotational = fit.as_ref().map_err(Clone::clone).map(|f| {
                    let slope = axes.log_slope(f.lags.0..=f.lags.1);
                    let d = D::D as f64 - 1.0;
                    Estimate {
                        mean: -slope.mean / d,
                        stderr: slope.stderr / d,
                        samples: slope.samples,
                    }
                });
                Some(BodyMotion {
                    msd,
                    fit,
                    axes,
                    rotational,
                })
            }
            (Some(_), _) => {
                notes.push(self.no_samples("bodies"));
                None
            }
            _ => None,
        };
        Report {
            dimension: D::D,
            equilibration: c.equilibration,
            shear_rate: c.shear_rate,
            profile_axis,
            profile,
            flow_fit,
            lees_edwards,
            mean_spin: self.mean_spin.iter().map(|s| s.estimate()).collect(),
            rdf,
            vacf,
            spin_acf,
            msd,
            green_kubo,
            polymer,
            ree_acf,
            bodies,
            notes,
        }
    }

    fn no_samples(&self, what: &str) -> String {
        format!(
            "{what}: no samples (sampling starts after run.equilibration = {} steps)",
            self.context.equilibration
        )
    }
}

fn flow_kind(c: &Context) -> Option<FlowShape> {
    if c.shear_rate != 0.0 {
        Some(FlowShape::Shear)
    } else if c.poiseuille_force != 0.0 {
        Some(FlowShape::Poiseuille)
    } else {
        None
    }
}

/// A fit of the `v_x(y)` profile.
#[derive(Clone, Debug)]
struct FlowFit {
    kind: FlowShape,
    /// γ̇ and u_0 (shear), or A and c (Poiseuille).
    parameters: [Estimate; 2],
    /// `n g / (2A)` (Poiseuille).
    viscosity: Option<Estimate>,
    chi2_per_dof: f64,
    length: f64,
}

impl FlowFit {
    fn velocity(&self, y: f64) -> f64 {
        self.parameters[0].mean * self.kind.basis(y, self.length) + self.parameters[1].mean
    }
}

/// The finished measurements of a run: tables, plots, summary entries.
#[derive(Clone, Debug)]
pub struct Report {
    dimension: usize,
    equilibration: u64,
    shear_rate: f64,
    profile_axis: Option<usize>,
    profile: Option<ProfileResult>,
    flow_fit: Option<FlowFit>,
    lees_edwards: Option<LeesEdwards>,
    mean_spin: Vec<Estimate>,
    rdf: Option<RdfResult>,
    vacf: Option<CorrelationResult>,
    spin_acf: Option<CorrelationResult>,
    msd: Option<(MsdResult, Result<DiffusionFit, String>)>,
    green_kubo: Option<GreenKuboResult>,
    polymer: Option<ChainResult>,
    /// The end-to-end autocorrelation per chain length.
    ree_acf: Vec<(usize, CorrelationResult)>,
    bodies: Option<BodyMotion>,
    notes: Vec<String>,
}

/// The free bodies' translational and rotational motion.
#[derive(Clone, Debug)]
pub struct BodyMotion {
    /// The mean-square displacement of their centres.
    pub msd: MsdResult,
    /// Its straight-line fit.
    pub fit: Result<DiffusionFit, String>,
    /// The correlation of their body axes, `⟨e_k(0)·e_k(t)⟩`.
    pub axes: CorrelationResult,
    /// `D_r` from the slope of `ln C` over the MSD fit's lags (NaN where C ≤ 0 there).
    pub rotational: Result<Estimate, String>,
}

/// The Lees–Edwards results.
#[derive(Clone, Copy, Debug)]
struct LeesEdwards {
    /// `⟨Π_yx⟩`, the flux of x-momentum across y-planes.
    momentum_flux: Estimate,
    /// `η = −⟨Π_yx⟩ / γ̇`.
    viscosity: Estimate,
    /// `⟨(Π_xy − Π_yx)/2⟩`.
    antisymmetric_stress: Estimate,
}

/// An estimate as JSON: mean, standard error (null when not finite) and samples.
pub fn estimate_json(e: &Estimate) -> Value {
    json!({ "mean": finite(e.mean), "stderr": finite(e.stderr), "samples": e.samples })
}

/// `mean ± stderr` with the error to two significant digits.
pub fn plus_minus(e: &Estimate) -> String {
    if !e.mean.is_finite() {
        return "n/a".into();
    }
    if !(e.stderr.is_finite() && e.stderr > 0.0) {
        return format!("{:.6} (no error estimate)", e.mean);
    }
    let decimals = (1.0 - e.stderr.log10().floor()).clamp(0.0, 12.0) as usize;
    format!("{:.*} ± {:.*}", decimals, e.mean, decimals, e.stderr)
}

impl Report {
    /// The profiles, when measured and sampled.
    pub fn profile(&self) -> Option<&ProfileResult> {
        self.profile.as_ref()
    }

    /// g(r), when measured and sampled.
    pub fn rdf(&self) -> Option<&RdfResult> {
        self.rdf.as_ref()
    }

    /// The velocity autocorrelation, when measured and sampled.
    pub fn vacf(&self) -> Option<&CorrelationResult> {
        self.vacf.as_ref()
    }

    /// The spin autocorrelation, when measured and sampled (and some type has spin).
    pub fn spin_acf(&self) -> Option<&CorrelationResult> {
        self.spin_acf.as_ref()
    }

    /// The mean-square displacement, when measured and sampled.
    pub fn msd(&self) -> Option<&MsdResult> {
        self.msd.as_ref().map(|m| &m.0)
    }

    /// The Green–Kubo viscosity, when measured and sampled.
    pub fn green_kubo(&self) -> Option<&GreenKuboResult> {
        self.green_kubo.as_ref()
    }

    /// The free bodies' motion, when measured and sampled.
    pub fn bodies(&self) -> Option<&BodyMotion> {
        self.bodies.as_ref()
    }

    /// The chain statics, when measured and sampled.
    pub fn polymer(&self) -> Option<&ChainResult> {
        self.polymer.as_ref()
    }

    /// The `"analysis"` object of `summary.json`.
    pub fn summary(&self) -> Value {
        let mut out = Map::new();
        out.insert("equilibration".into(), json!(self.equilibration));
        if let Some(le) = &self.lees_edwards {
            out.insert(
                "lees_edwards".into(),
                json!({
                    "shear_rate": self.shear_rate,
                    "pressure_yx": estimate_json(&le.momentum_flux),
                    "viscosity": estimate_json(&le.viscosity),
                    "antisymmetric_stress": estimate_json(&le.antisymmetric_stress),
                }),
            );
        }
        if let Some(p) = &self.profile {
            let mut o = Map::new();
            o.insert("axis".into(), json!(AXES[p.axis]));
            o.insert("bins".into(), json!(p.centres.len()));
            o.insert("samples".into(), json!(p.samples));
            // Each slab's temperature is relative to its own mean flow: their mean is
            // the temperature of a driven fluid (the thermo column includes the flow).
            let t = &p.temperature;
            if !t.is_empty() {
                let k = t.len() as f64;
                let mean = t.iter().map(|e| e.mean).sum::<f64>() / k;
                let err = t.iter().map(|e| e.stderr * e.stderr).sum::<f64>().sqrt() / k;
                o.insert(
                    "mean_temperature".into(),
                    json!({ "mean": finite(mean), "stderr": finite(err), "samples": p.samples }),
                );
            }
            if let Some(f) = &self.flow_fit {
                let [a, b] = &f.parameters;
                let fit = match f.kind {
                    FlowShape::Shear => json!({
                        "shear_rate": estimate_json(a),
                        "imposed_shear_rate": self.shear_rate,
                        "velocity_at_centre": estimate_json(b),
                        "chi2_per_dof": finite(f.chi2_per_dof),
                    }),
                    FlowShape::Poiseuille => json!({
                        "viscosity": f.viscosity.as_ref().map(estimate_json),
                        "amplitude": estimate_json(a),
                        "offset": estimate_json(b),
                        "chi2_per_dof": finite(f.chi2_per_dof),
                    }),
                };
                let key = match f.kind {
                    FlowShape::Shear => "shear_fit",
                    FlowShape::Poiseuille => "poiseuille_fit",
                };
                o.insert(key.into(), fit);
            }
            out.insert("profile".into(), Value::Object(o));
        }
        if !self.mean_spin.is_empty() {
            let mut o = Map::new();
            for (k, e) in self.mean_spin.iter().enumerate() {
                o.insert(format!("omega_{}", self.spin_axis(k)), estimate_json(e));
            }
            if self.shear_rate != 0.0 {
                o.insert("expected_omega_z".into(), json!(-0.5 * self.shear_rate));
            }
            out.insert("mean_spin".into(), Value::Object(o));
        }
        if let Some(g) = &self.green_kubo {
            out.insert(
                "green_kubo".into(),
                json!({
                    "viscosity": estimate_json(&g.viscosity),
                    "rotational_viscosity": g.rotational.as_ref().map(|r| estimate_json(&r.viscosity)),
                    "flow_viscosity": g.flow_viscosity().map(|e| estimate_json(&e)),
                    "components": match g.components {
                        ShearComponents::OffDiagonal => "off-diagonal",
                        ShearComponents::Traceless => "traceless",
                    },
                    "max_lag_time": g.times().last().copied().unwrap_or(0.0),
                }),
            );
        }
        if let Some(b) = &self.bodies {
            let mut o = msd_json(&b.msd, &b.fit);
            if let Ok(r) = &b.rotational {
                o.insert("rotational_diffusion".into(), estimate_json(r));
            }
            out.insert("bodies".into(), Value::Object(o));
        }
        if let Some((r, fit)) = &self.msd {
            out.insert("msd".into(), Value::Object(msd_json(r, fit)));
        }
        if let Some(v) = &self.vacf {
            out.insert(
                "vacf".into(),
                json!({
                    "diffusion": estimate_json(&v.self_diffusion()),
                    "decay_time": estimate_json(&v.decay_time),
                    "samples": v.blocks.samples,
                }),
            );
        }
        if let Some(w) = &self.spin_acf {
            out.insert(
                "spin_acf".into(),
                json!({
                    "decay_time": estimate_json(&w.decay_time),
                    "fitted_decay_time": estimate_json(&w.fitted_decay_time),
                    "samples": w.blocks.samples,
                }),
            );
        }
        if let Some(r) = &self.rdf {
            let (position, height) = self.rdf_peak(r);
            out.insert(
                "rdf".into(),
                json!({
                    "first_peak": { "position": estimate_json(&position), "height": estimate_json(&height) },
                    "samples": r.blocks.samples,
                }),
            );
        }
        if let Some(p) = &self.polymer {
            let per_length: Vec<Value> = (0..p.lengths.len())
                .map(|k| {
                    let mut o = json!({
                        "length": p.lengths[k],
                        "chains": p.counts[k],
                        "bond_length_squared": estimate_json(&p.b2[k]),
                        "end_to_end_squared": estimate_json(&p.ree2[k]),
                        "gyration_radius_squared": estimate_json(&p.rg2[k]),
                    });
                    if let Some((_, c)) = self.ree_acf.iter().find(|(l, _)| *l == p.lengths[k]) {
                        o["end_to_end_decay_time"] = estimate_json(&c.decay_time);
                        o["end_to_end_fitted_decay_time"] = estimate_json(&c.fitted_decay_time);
                    }
                    o
                })
                .collect();
            out.insert(
                "polymer".into(),
                json!({
                    "chains": per_length,
                    "bonds_beyond_histogram": finite(p.beyond),
                    "samples": p.samples,
                }),
            );
        }
        if !self.notes.is_empty() {
            out.insert("notes".into(), json!(self.notes));
        }
        Value::Object(out)
    }

    fn spin_axis(&self, k: usize) -> &'static str {
        if self.dimension == 2 {
            "z"
        } else {
            AXES[k]
        }
    }

    fn rdf_peak(&self, r: &RdfResult) -> (Estimate, Estimate) {
        let n = r.r.len();
        let (centres, dr) = (&r.r, r.bin_width);
        let position = r.blocks.functional(|g| first_peak(&g[..n], centres, dr).0);
        let height = r.blocks.functional(|g| first_peak(&g[..n], centres, dr).1);
        (position, height)
    }

    /// A few lines for the user, one per result.
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!(
            "measurements (after {} equilibration steps):",
            self.equilibration
        )];
        let mut line = |what: &str, value: String| out.push(format!("  {what:<28} {value}"));
        if let Some(le) = &self.lees_edwards {
            line(
                "viscosity, Lees–Edwards",
                format!(
                    "η = {}  (γ̇ = {}, ⟨Π_yx⟩ = {})",
                    plus_minus(&le.viscosity),
                    self.shear_rate,
                    plus_minus(&le.momentum_flux)
                ),
            );
            line(
                "antisymmetric stress",
                format!("⟨(Π_xy − Π_yx)/2⟩ = {}", plus_minus(&le.antisymmetric_stress)),
            );
        }
        if let Some(f) = self.flow_fit.as_ref().filter(|f| f.kind == FlowShape::Shear) {
            line(
                "shear rate, profile fit",
                format!(
                    "γ̇ = {}  (imposed {}, χ²/dof = {:.2})",
                    plus_minus(&f.parameters[0]),
                    self.shear_rate,
                    f.chi2_per_dof
                ),
            );
        }
        if !self.mean_spin.is_empty() {
            let parts: Vec<String> = self
                .mean_spin
                .iter()
                .enumerate()
                .map(|(k, e)| format!("ω_{} = {}", self.spin_axis(k), plus_minus(e)))
                .collect();
            let expected = if self.shear_rate != 0.0 {
                format!("  (−γ̇/2 = {})", -0.5 * self.shear_rate)
            } else {
                String::new()
            };
            line("mean spin", parts.join(", ") + &expected);
        }
        if let Some(f) = self.flow_fit.as_ref().filter(|f| f.kind == FlowShape::Poiseuille) {
            let eta = f.viscosity.as_ref().map_or("n/a".into(), plus_minus);
            line(
                "viscosity, Poiseuille fit",
                format!("η = {eta}  (χ²/dof = {:.2})", f.chi2_per_dof),
            );
        }
        if let Some(g) = &self.green_kubo {
            line("viscosity, Green–Kubo", format!("η = {}", plus_minus(&g.viscosity)));
            if let Some(r) = &g.rotational {
                line(
                    "rotational viscosity, G–K",
                    format!(
                        "η_r = {}  (a shear flow sees η + η_r = {})",
                        plus_minus(&r.viscosity),
                        plus_minus(&r.flow_viscosity)
                    ),
                );
            }
        }
        if let Some((_, Ok(f))) = &self.msd {
            line("self-diffusion, MSD", format!("D = {}", plus_minus(&f.coefficient)));
        }
        if let Some(b) = &self.bodies {
            if let Ok(f) = &b.fit {
                line("body diffusion, MSD", format!("D = {}", plus_minus(&f.coefficient)));
            }
            if let Ok(r) = &b.rotational {
                line("body rotational diffusion", format!("D_r = {}", plus_minus(r)));
            }
        }
        if let Some(v) = &self.vacf {
            line(
                "self-diffusion, VACF",
                format!("D = {}", plus_minus(&v.self_diffusion())),
            );
        }
        if let Some(w) = &self.spin_acf {
            line("spin decay time", format!("τ = {}", plus_minus(&w.decay_time)));
        }
        if let Some(r) = &self.rdf {
            let (position, height) = self.rdf_peak(r);
            line(
                "g(r) first peak",
                format!("r = {}, g = {}", plus_minus(&position), plus_minus(&height)),
            );
        }
        if let Some(p) = &self.polymer {
            for k in 0..p.lengths.len() {
                line(
                    &format!("chains of {} beads ({})", p.lengths[k], p.counts[k]),
                    format!(
                        "⟨b²⟩ = {}, ⟨R_ee²⟩ = {}, ⟨R_g²⟩ = {}{}",
                        plus_minus(&p.b2[k]),
                        plus_minus(&p.ree2[k]),
                        plus_minus(&p.rg2[k]),
                        match self.ree_acf.iter().find(|(l, _)| *l == p.lengths[k]) {
                            Some((_, c)) => format!(", τ_ee = {}", plus_minus(&c.fitted_decay_time)),
                            None => String::new(),
                        }
                    ),
                );
            }
        }
        for n in &self.notes {
            out.push(format!("  note: {n}"));
        }
        out
    }

    /// The tables of the measurements, as their CSV files hold them: `(name, text)`
    /// with the name of the file without `.csv` (`profile`, `rdf`, `vacf`,
    /// `spin_acf`, `msd`, `green_kubo`).
    pub fn tables(&self) -> Vec<(&'static str, String)> {
        let mut out = vec![];
        let mut table = |name: &'static str, write: &dyn Fn(&mut Vec<u8>) -> std::io::Result<()>| {
            let mut bytes = Vec::new();
            write(&mut bytes).expect("a table is written into memory");
            out.push((name, String::from_utf8(bytes).expect("tables are UTF-8")));
        };
        if let Some(p) = &self.profile {
            table("profile", &|w| p.write_csv(w));
        }
        if let Some(r) = &self.rdf {
            table("rdf", &|w| r.write_csv(w));
        }
        if let Some(v) = &self.vacf {
            table("vacf", &|w| v.write_csv(w));
        }
        if let Some(w) = &self.spin_acf {
            table("spin_acf", &|out| w.write_csv(out));
        }
        if let Some((m, _)) = &self.msd {
            table("msd", &|w| m.write_csv(w));
        }
        if let Some(b) = &self.bodies {
            table("body_msd", &|w| b.msd.write_csv(w));
            table("body_orientation", &|w| b.axes.write_csv(w));
        }
        if let Some(g) = &self.green_kubo {
            table("green_kubo", &|w| g.write_csv(w));
        }
        if let Some(p) = &self.polymer {
            table("polymer", &|w| p.write_csv(w));
            table("polymer_bonds", &|w| p.write_bond_csv(w));
        }
        if !self.ree_acf.is_empty() {
            table("polymer_ree_acf", &|w| write_ree_acf(w, &self.ree_acf));
        }
        out
    }

    /// Write the tables and plots into `dir`; returns notes on plots that could not be
    /// drawn (a table that cannot be written is an error).
    pub fn write_files(&self, dir: &Path) -> Result<Vec<String>, String> {
        let mut notes = vec![];
        let table = |name: &str, write: &dyn Fn(std::io::BufWriter<std::fs::File>) -> std::io::Result<()>| {
            let path = dir.join(name);
            let f = std::fs::File::create(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
            write(std::io::BufWriter::new(f)).map_err(|e| format!("cannot write {}: {e}", path.display()))
        };
        let mut plotted = |r: Result<(), fpmd_analysis::plot::PlotError>, name: &str| {
            if let Err(e) = r {
                notes.push(format!("{name}: not drawn ({e})"));
            }
        };
        if let Some(p) = &self.profile {
            table("profile.csv", &|w| p.write_csv(w))?;
            for (name, r) in self.profile_plots(dir, p) {
                plotted(r, name);
            }
        }
        if let Some(r) = &self.rdf {
            table("rdf.csv", &|w| r.write_csv(w))?;
            plotted(
                rdf_plot(&dir.join("rdf.png"), "Radial distribution function", r),
                "rdf.png",
            );
        }
        if let Some(v) = &self.vacf {
            table("vacf.csv", &|w| v.write_csv(w))?;
            let r = correlation_png(
                &dir.join("vacf.png"),
                "Velocity autocorrelation",
                "⟨v(0)·v(t)⟩ / ⟨v²⟩",
                v,
            );
            plotted(r, "vacf.png");
        }
        if let Some(w) = &self.spin_acf {
            table("spin_acf.csv", &|out| w.write_csv(out))?;
            let r = correlation_png(
                &dir.join("spin_acf.png"),
                "Spin autocorrelation",
                "⟨ω(0)·ω(t)⟩ / ⟨ω²⟩",
                w,
            );
            plotted(r, "spin_acf.png");
        }
        if let Some((m, fit)) = &self.msd {
            table("msd.csv", &|w| m.write_csv(w))?;
            let r = msd_png(&dir.join("msd.png"), "Mean-square displacement", m, fit);
            plotted(r, "msd.png");
        }
        if let Some(b) = &self.bodies {
            table("body_msd.csv", &|w| b.msd.write_csv(w))?;
            let r = msd_png(
                &dir.join("body_msd.png"),
                "Bodies: mean-square displacement",
                &b.msd,
                &b.fit,
            );
            plotted(r, "body_msd.png");
            table("body_orientation.csv", &|w| b.axes.write_csv(w))?;
            let r = correlation_png(
                &dir.join("body_orientation.png"),
                "Bodies: correlation of the body axes",
                "⟨e(0)·e(t)⟩",
                &b.axes,
            );
            plotted(r, "body_orientation.png");
        }
        if let Some(g) = &self.green_kubo {
            table("green_kubo.csv", &|w| g.write_csv(w))?;
            let (y, e) = split_estimates(&g.running_viscosity);
            let label = format!("η = {}", plus_minus(&g.viscosity));
            let y_label = format!("η(t) = V/kT ∫₀ᵗ ⟨P(0) P(s)⟩ ds ({})", viscosity_unit(self.dimension));
            let r = correlation_plot(
                &dir.join("green_kubo.png"),
                &Axes {
                    title: "Green–Kubo viscosity",
                    x_label: "t (τ)",
                    y_label: &y_label,
                },
                &Points {
                    x: &g.times(),
                    y: &y,
                    err: Some(&e),
                    label: &label,
                },
                None,
            );
            plotted(r, "green_kubo.png");
        }
        if let Some(p) = &self.polymer {
            table("polymer.csv", &|w| p.write_csv(w))?;
            table("polymer_bonds.csv", &|w| p.write_bond_csv(w))?;
            if let Some((l, c)) = self.ree_acf.last() {
                table("polymer_ree_acf.csv", &|w| write_ree_acf(w, &self.ree_acf))?;
                let title = format!("End-to-end vector autocorrelation, N = {l}");
                let r = correlation_png(
                    &dir.join("polymer_ree_acf.png"),
                    &title,
                    "⟨R_ee(0)·R_ee(t)⟩ / ⟨R_ee²⟩",
                    c,
                );
                plotted(r, "polymer_ree_acf.png");
            }
            let (y, e) = split_estimates(&p.bond_density);
            let r = correlation_plot(
                &dir.join("polymer_bonds.png"),
                &Axes {
                    title: "Bond-length distribution",
                    x_label: "b (ℓ)",
                    y_label: "p(b) (ℓ⁻¹)",
                },
                &Points {
                    x: &p.r,
                    y: &y,
                    err: Some(&e),
                    label: "measured",
                },
                None,
            );
            plotted(r, "polymer_bonds.png");
            if p.lengths.len() > 1 {
                let n: Vec<f64> = p.lengths.iter().map(|&l| l as f64).collect();
                let (y, e) = split_estimates(&p.rg2);
                let r = profile_plot(
                    &dir.join("polymer_sizes.png"),
                    &Axes {
                        title: "Radius of gyration",
                        x_label: "N (beads)",
                        y_label: "⟨R_g²⟩ (ℓ²)",
                    },
                    &Points {
                        x: &n,
                        y: &y,
                        err: Some(&e),
                        label: "measured",
                    },
                    None,
                );
                plotted(r, "polymer_sizes.png");
            }
        }
        Ok(notes)
    }

    fn profile_plots(
        &self,
        dir: &Path,
        p: &ProfileResult,
    ) -> Vec<(&'static str, Result<(), fpmd_analysis::plot::PlotError>)> {
        let axis = AXES[self.profile_axis.unwrap_or(p.axis)];
        let x_label = format!("{axis} (ℓ)");
        let volume = if self.dimension == 2 { "ℓ⁻²" } else { "ℓ⁻³" };
        let mut out = vec![];
        let mut draw =
            |name: &'static str, title: &str, y_label: &str, e: &[Estimate], reference: Option<&Reference>| {
                let (y, err) = split_estimates(e);
                let r = profile_plot(
                    &dir.join(name),
                    &Axes {
                        title,
                        x_label: &x_label,
                        y_label,
                    },
                    &Points {
                        x: &p.centres,
                        y: &y,
                        err: Some(&err),
                        label: "measured",
                    },
                    reference,
                );
                out.push((name, r));
            };
        // The velocity along the flow direction x, with the fit that applies.
        let fit_label = self.flow_fit.as_ref().map_or(String::new(), |f| match f.kind {
            FlowShape::Shear => format!("fit, shear rate {}", plus_minus(&f.parameters[0])),
            FlowShape::Poiseuille => format!(
                "Poiseuille fit, η = {}",
                f.viscosity.as_ref().map_or("n/a".into(), plus_minus)
            ),
        });
        let fit_curve = self.flow_fit.clone().map(|f| move |y: f64| f.velocity(y));
        let reference = fit_curve.as_ref().map(|f| Reference { label: &fit_label, f });
        draw(
            "profile_velocity.png",
            "Velocity profile",
            "v_x (ℓ/τ)",
            &p.velocity[0],
            reference.as_ref(),
        );
        draw(
            "profile_density.png",
            "Number density",
            &format!("n ({volume})"),
            &p.density,
            None,
        );
        draw(
            "profile_temperature.png",
            "Kinetic temperature",
            "kT (ε)",
            &p.temperature,
            None,
        );
        if !self.mean_spin.is_empty() {
            let half_vorticity = -0.5 * self.shear_rate;
            let constant = move |_: f64| half_vorticity;
            let spin_ref = (self.shear_rate != 0.0).then_some(Reference {
                label: "−(shear rate)/2",
                f: &constant,
            });
            let last = p.spin.len() - 1;
            draw(
                "profile_spin.png",
                "Mean spin",
                "ω_z (τ⁻¹)",
                &p.spin[last],
                spin_ref.as_ref(),
            );
        }
        if let Some(s) = &p.stress {
            let label = format!("Π_{axis}x (ε {volume})");
            // Under shear, the mean over the box from the thermo rows.
            let mean = self
                .lees_edwards
                .filter(|_| axis == "y")
                .map(|le| le.momentum_flux.mean);
            let level = move |_: f64| mean.unwrap_or(f64::NAN);
            let box_mean = mean.map(|_| Reference {
                label: "⟨Π_yx⟩ of the box",
                f: &level,
            });
            draw("profile_stress.png", "Shear stress", &label, s, box_mean.as_ref());
        }
        out
    }
}

/// The unit of a viscosity in D dimensions: mass per length^(D-2) per time.
fn viscosity_unit(dimension: usize) -> &'static str {
    if dimension == 2 {
        "m τ⁻¹"
    } else {
        "m ℓ⁻¹ τ⁻¹"
    }
}

/// A normalised correlation function with its exponential fit.
/// The end-to-end autocorrelations, normalised: `t,N,acf,acf_err`, one block of rows
/// per chain length.
fn write_ree_acf(mut w: impl std::io::Write, acfs: &[(usize, CorrelationResult)]) -> std::io::Result<()> {
    writeln!(w, "t,N,acf,acf_err")?;
    for (l, c) in acfs {
        for (t, e) in c.times().iter().zip(&c.normalized) {
            writeln!(w, "{t},{l},{},{}", e.mean, e.stderr)?;
        }
    }
    Ok(())
}

/// A mean-square displacement's samples and the diffusion of its fit (or why there is
/// none), for summary.json.
fn msd_json(m: &MsdResult, fit: &Result<DiffusionFit, String>) -> Map<String, Value> {
    let mut o = Map::new();
    o.insert("samples".into(), json!(m.blocks.samples));
    match fit {
        Ok(f) => {
            o.insert("diffusion".into(), estimate_json(&f.coefficient));
            o.insert("fit_lags".into(), json!([f.lags.0, f.lags.1]));
        }
        Err(e) => {
            o.insert("diffusion".into(), Value::Null);
            o.insert("note".into(), json!(e));
        }
    }
    o
}

/// A mean-square displacement and its straight-line fit, as a PNG.
fn msd_png(
    path: &Path,
    title: &str,
    m: &MsdResult,
    fit: &Result<DiffusionFit, String>,
) -> Result<(), fpmd_analysis::plot::PlotError> {
    let (y, e) = split_estimates(&m.msd);
    let two_d = 2.0 * m.dimension as f64;
    let line = fit
        .as_ref()
        .ok()
        .map(|f| (two_d * f.coefficient.mean, f.intercept.mean, plus_minus(&f.coefficient)));
    let f = line.as_ref().map(|(a, b, _)| move |t: f64| a * t + b);
    let label = line.as_ref().map(|l| format!("fit, D = {}", l.2)).unwrap_or_default();
    let reference = f.as_ref().map(|f| Reference { label: &label, f });
    correlation_plot(
        path,
        &Axes {
            title,
            x_label: "t (τ)",
            y_label: "⟨|r(t) − r(0)|²⟩ (ℓ²)",
        },
        &Points {
            x: &m.times(),
            y: &y,
            err: Some(&e),
            label: "measured",
        },
        reference.as_ref(),
    )
}

fn correlation_png(
    path: &Path,
    title: &str,
    y_label: &str,
    c: &CorrelationResult,
) -> Result<(), fpmd_analysis::plot::PlotError> {
    let (y, e) = split_estimates(&c.normalized);
    let tau = c.fitted_decay_time.mean;
    let exp = move |t: f64| (-t / tau).exp();
    let label = format!("exp(−t/τ), τ = {}", plus_minus(&c.fitted_decay_time));
    let reference = tau.is_finite().then(|| Reference { label: &label, f: &exp });
    correlation_plot(
        path,
        &Axes {
            title,
            x_label: "t (τ)",
            y_label,
        },
        &Points {
            x: &c.times(),
            y: &y,
            err: Some(&e),
            label: "measured",
        },
        reference.as_ref(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_written_to_two_digits() {
        let e = |mean, stderr| Estimate {
            mean,
            stderr,
            samples: 10,
        };
        assert_eq!(plus_minus(&e(2.34567, 0.0123)), "2.346 ± 0.012");
        assert_eq!(plus_minus(&e(123.4, 5.0)), "123.4 ± 5.0");
        assert_eq!(plus_minus(&e(1234.0, 56.0)), "1234 ± 56");
        assert_eq!(plus_minus(&e(f64::NAN, 1.0)), "n/a");
    }
}
