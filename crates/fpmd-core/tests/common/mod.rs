//! Helpers shared by the integration tests: small models, systems and comparisons.
//!
//! Every test binary includes this module and uses a different part of it.
#![allow(dead_code)]

use fpmd_core::model::{NoiseSource, PairModel};
use fpmd_core::prelude::*;
use fpmd_core::rng::{Rng, Stream};
use std::sync::Arc;

/// One particle type of mass `mass`, spin inertia `inertia` (`None`: frozen spin).
pub fn one_type(mass: f64, inertia: Option<f64>) -> Vec<ParticleType> {
    vec![ParticleType {
        name: "fluid".into(),
        mass,
        inertia,
    }]
}

/// A friction-form dissipation with the weights `(1 - r/r_c)^2` for both parts.
pub fn friction(gamma_par: f64, gamma_perp: f64) -> Dissipation {
    Dissipation::Friction {
        gamma_par,
        gamma_perp,
        weight_par: Weight::Power { s: 2.0 },
        weight_perp: Weight::Power { s: 2.0 },
    }
}

/// A one-type model with cutoff 1.
pub fn model_spec(
    dimension: usize,
    kt: f64,
    number_density: f64,
    types: Vec<ParticleType>,
    conservative: Conservative,
    dissipation: Dissipation,
) -> ModelSpec {
    ModelSpec {
        dimension,
        kt,
        number_density,
        types,
        pairs: vec![PairSpec {
            types: (0, 0),
            cutoff: 1.0,
            conservative,
            dissipation,
        }],
    }
}

/// The fluid particle model of docs/model.md §2 as "checked end to end" there:
/// `a`, `γ_par = γ_perp = γ` with weights `(1 - r)^2`, mass 1, inertia `inertia`.
pub fn fpm_model(dimension: usize, kt: f64, density: f64, a: f64, gamma: f64, inertia: Option<f64>) -> Model {
    Model::new(&model_spec(
        dimension,
        kt,
        density,
        one_type(1.0, inertia),
        Conservative::Dpd { a },
        friction(gamma, gamma),
    ))
    .expect("model resolves")
}

/// Settings with the projected or matrix noise and the GW velocity Verlet.
pub fn settings(timestep: f64, lambda: f64, noise_form: NoiseForm, seed: u64) -> Settings {
    Settings {
        timestep,
        integrator: Integrator::DpdVelocityVerlet { lambda },
        noise_form,
        seed,
    }
}

/// A noise source for direct calls of `pair_force`.
pub fn noise_source(seed: u64, step: u64, scale: f64, form: NoiseForm) -> NoiseSource {
    NoiseSource {
        rng: Rng::new(seed, Stream::PairNoise),
        step,
        stage: 0,
        scale,
        form,
    }
}

/// Resolve a single pair directly (mass 1, number density 3).
pub fn pair_model(dimension: usize, kt: f64, conservative: Conservative, dissipation: Dissipation) -> PairModel {
    let spec = PairSpec {
        types: (0, 0),
        cutoff: 1.0,
        conservative,
        dissipation,
    };
    PairModel::new(&spec, dimension, kt, 3.0, 1.0).expect("pair resolves")
}

/// A deterministic stream of uniforms in [-1, 1) for building test inputs (not the
/// simulation's own streams: a different seed).
pub struct Uniforms {
    rng: Rng,
    count: u32,
    buffer: Vec<f64>,
}

impl Uniforms {
    pub fn new(seed: u64) -> Self {
        Uniforms {
            rng: Rng::new(seed, Stream::InitialTypes),
            count: 0,
            buffer: vec![],
        }
    }
    /// Uniform in [-1, 1).
    pub fn next(&mut self) -> f64 {
        if self.buffer.is_empty() {
            let u = self.rng.particle_uniforms(7, 7, 7, self.count);
            self.count += 1;
            self.buffer.extend(u.iter().map(|x| 2.0 * x - 1.0));
        }
        self.buffer.pop().unwrap()
    }
    /// A vector with components uniform in [-s, s).
    pub fn vector<V: VectorOps>(&mut self, s: f64) -> V {
        let mut v = V::zero();
        for k in 0..V::LEN {
            v[k] = s * self.next();
        }
        v
    }
}

/// The bits of every position, velocity and spin, in tag order, with the images.
pub fn state_bits<D: Dim>(p: &Particles<D>) -> Vec<u64> {
    let idx = p.index_by_tag();
    let mut out = vec![];
    for &i in &idx {
        for k in 0..D::D {
            out.push(p.positions[i][k].to_bits());
            out.push(p.velocities[i][k].to_bits());
        }
        for k in 0..D::SPIN_DOF {
            out.push(p.spins[i][k].to_bits());
        }
        for k in 0..3 {
            out.push(p.images[i][k] as u64);
        }
    }
    out
}

/// Assert two states are bitwise identical, naming the first difference.
pub fn assert_same_state<D: Dim>(a: &Particles<D>, b: &Particles<D>, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: particle counts");
    let (x, y) = (state_bits(a), state_bits(b));
    if let Some(k) = x.iter().zip(&y).position(|(p, q)| p != q) {
        panic!(
            "{what}: states differ at word {k} of {} ({:#x} vs {:#x})",
            x.len(),
            x[k],
            y[k]
        );
    }
}

/// A jittered simple-cubic (square in 2D) lattice of `per_side^D` particles with
/// spacing `spacing` starting at `origin`, velocities and spins Maxwellian at `kt`
/// (mass 1, inertia `inertia`), zero total momentum.
pub fn lattice<D: Dim>(
    per_side: usize,
    spacing: f64,
    origin: [f64; 3],
    kt: f64,
    inertia: f64,
    seed: u64,
) -> Particles<D> {
    let n = per_side.pow(D::D as u32);
    let mut p = Particles::<D>::new(n);
    let rng = Rng::new(seed, Stream::InitialVelocities);
    let mut jitter = Uniforms::new(seed);
    for i in 0..n {
        let mut rest = i;
        for k in 0..D::D {
            let c = rest % per_side;
            rest /= per_side;
            p.positions[i][k] = origin[k] + spacing * (c as f64 + 0.1 * jitter.next());
        }
        let xv = rng.particle_normals(0, 0, 0, i as u32);
        let xw = rng.particle_normals(0, 1, 0, i as u32);
        for k in 0..D::D {
            p.velocities[i][k] = kt.sqrt() * xv[k];
        }
        for k in 0..D::SPIN_DOF {
            p.spins[i][k] = (kt / inertia).sqrt() * xw[k];
        }
    }
    let mut mean = D::Vector::zero();
    for v in &p.velocities {
        mean += *v;
    }
    let mean = mean * (1.0 / n as f64);
    for v in &mut p.velocities {
        *v -= mean;
    }
    p
}

/// A conservative pair potential with a soft repulsive core and an attractive well,
/// `V(q) = (1 - q)^2 (0.3 - q)`, `q = r/r_c`, used (through the smoothed-particle
/// pressure term) to hold an open-box droplet together. Its minimum is at q = 0.533.
#[derive(Debug)]
pub struct Cohesive;

impl WeightFunction for Cohesive {
    fn name(&self) -> String {
        "cohesive".into()
    }
    fn value(&self, r: f64, cutoff: f64) -> f64 {
        let q = r / cutoff;
        (1.0 - q) * (1.0 - q) * (0.3 - q)
    }
    fn derivative(&self, r: f64, cutoff: f64) -> f64 {
        let q = r / cutoff;
        // d/dq [(1-q)^2 (0.3-q)] = -(1-q)(1.6 - 3q)
        -(1.0 - q) * (1.6 - 3.0 * q) / cutoff
    }
    fn second_derivative(&self, r: f64, cutoff: f64) -> f64 {
        let q = r / cutoff;
        (4.6 - 6.0 * q) / (cutoff * cutoff)
    }
}

/// The conservative term `V(r) = depth_scale · (1 - r)^2 (0.3 - r)` (cutoff 1), stated
/// as a smoothed-particle pressure: `V = 2 p0 W / (m n0²)` with `W = norm · w`, so
/// `p0 = depth_scale m n0² / (2 norm)`.
pub fn cohesive_conservative(dimension: usize, scale: f64, number_density: f64) -> Conservative {
    let kernel = Weight::Custom(Arc::new(Cohesive));
    let norm = fpmd_core::model::Kernel::new(kernel.clone(), 1.0, dimension).norm;
    Conservative::Smoothed {
        pressure: scale * number_density * number_density / (2.0 * norm),
        kernel,
        number_density: Some(number_density),
    }
}

/// The spin angular momentum `Σ_i I ω_i` (one type of inertia `inertia`).
pub fn spin_momentum<D: Dim>(p: &Particles<D>, inertia: f64) -> [f64; 3] {
    let mut s = [0.0; 3];
    for w in &p.spins {
        let w = D::spin_xyz(*w);
        for a in 0..3 {
            s[a] += inertia * w[a];
        }
    }
    s
}

/// The scale of the total angular momentum: `Σ_i (m |r_i × v_i| + I |ω_i|)` (mass 1).
pub fn angular_momentum_scale<D: Dim>(p: &Particles<D>, inertia: f64) -> f64 {
    use fpmd_core::math::{Vect, D3};
    let mut s = 0.0;
    for i in 0..p.len() {
        let r = Vect(D::vector_xyz(p.positions[i]));
        let v = Vect(D::vector_xyz(p.velocities[i]));
        s += D3::cross_vv(r, v).norm();
        s += inertia * Vect(D::spin_xyz(p.spins[i])).norm();
    }
    s
}

/// `|a - b|` over the first three components.
pub fn diff3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Each particle's share of the virial of the last step (pairs and force terms) sums
/// to the whole virial, component by component, to round-off.
pub fn assert_stresses_sum_to_the_virial<D: Dim>(sim: &Simulation<D>, what: &str) {
    let vir = *sim.virial().expect("the step computed the virial");
    let per = sim.particle_stress().expect("requested");
    for a in 0..3 {
        for c in 0..3 {
            let want = vir.conservative[a][c] + vir.dissipative[a][c] + vir.random[a][c];
            let got: f64 = per.iter().map(|t| t[a][c]).sum();
            assert!(
                (got - want).abs() < 1e-9 * (1.0 + want.abs()),
                "{what} [{a}][{c}]: {got} vs {want}"
            );
        }
    }
}
