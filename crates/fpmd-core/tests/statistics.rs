//! Statistics with honest error bars.
//!
//! * The pair noise, literal (D×D matrix) and projected, has the covariance
//!   `(2 kT / dt) (f_par e e + f_perp (1 - e e))` of the fluctuation–dissipation theorem
//!   (docs/model.md §2), is white in time and independent between pairs.
//! * At equilibrium (docs/model.md §3, Gibbs): translational and rotational temperatures
//!   equal kT, and velocities and spins are Gaussian, in 2D and 3D.
//!
//! Every tolerance is 4 standard errors: of a sample variance for the noise (known
//! zero mean, Gaussian: `Var(x_a x_b) = Σ_aa Σ_bb + Σ_ab²`), and block-averaged
//! (`fpmd_core::stats::block_average`) for the correlated time series of a run.

mod common;

use common::*;
use fpmd_core::math::{Vect, D2, D3};
use fpmd_core::model::{pair_force, PairModel};
use fpmd_core::prelude::*;
use fpmd_core::stats::{block_average, Estimate};
use std::sync::OnceLock;

/// Noise-amplitude model with Ã, B̃, C̃ all non-zero and of different ranges, so that
/// the literal noise uses its traceless-symmetric, trace and antisymmetric parts and
/// `f_par ≠ f_perp`: σ = 3, kT = 1.2, m = 1, Ã = 0.8 (1-r), B̃ = 1.1 (1-r)^½,
/// C̃ = 0.6 (1-r)^1.5.
const KT: f64 = 1.2;
const SIGMA: f64 = 3.0;

fn noise_model(dimension: usize) -> PairModel {
    let amp = |amplitude: f64, s: f64| Amplitude {
        amplitude,
        weight: Weight::Power { s },
    };
    pair_model(
        dimension,
        KT,
        Conservative::None,
        Dissipation::NoiseAmplitudes {
            sigma: SIGMA,
            a_tilde: amp(0.8, 1.0),
            b_tilde: amp(1.1, 0.5),
            c_tilde: amp(0.6, 1.5),
        },
    )
}

/// `(f_par, f_perp)` by hand from eq. AB: `γm = σ²m²/(2kT)`,
/// `f_par = γm [Ã²(1-1/D) + B̃²/D]`, `f_perp = γm (Ã² + C̃²)/2`.
fn frictions_by_hand(dimension: usize, r: f64) -> (f64, f64) {
    let d = dimension as f64;
    let gm = SIGMA * SIGMA / (2.0 * KT);
    let x = 1.0 - r;
    let (a2, b2, c2) = (0.64 * x * x, 1.21 * x, 0.36 * x * x * x);
    (gm * (a2 * (1.0 - 1.0 / d) + b2 / d), gm * (a2 + c2) / 2.0)
}

/// The random pair force at `samples` different step counters for one geometry:
/// its sample covariance tensor against `(2kT/dt)(f_par e e + f_perp (1 - e e))`.
fn check_noise_covariance<D: Dim>(rij: D::Vector, form: NoiseForm, samples: u64) {
    let d = D::D;
    let pm = noise_model(d);
    let dt = 0.01;
    let scale = (2.0 * KT / dt).sqrt();
    let r2 = rij.dot(rij);
    let r = r2.sqrt();
    let (fpar, fperp) = frictions_by_hand(d, r);
    assert!((pm.friction_par.value(r, 1.0) - fpar).abs() < 1e-12 * fpar);
    assert!((pm.friction_perp.value(r, 1.0) - fperp).abs() < 1e-12 * fperp);
    assert!(
        (fpar / fperp - 1.0).abs() > 0.2,
        "the test needs f_par and f_perp to differ"
    );
    let e: Vec<f64> = (0..d).map(|k| rij[k] / r).collect();
    let want: Vec<Vec<f64>> = (0..d)
        .map(|a| {
            (0..d)
                .map(|b| {
                    let ee = e[a] * e[b];
                    let delta = if a == b { 1.0 } else { 0.0 };
                    scale * scale * (fpar * ee + fperp * (delta - ee))
                })
                .collect()
        })
        .collect();
    let zero_v = D::Vector::zero();
    let zero_w = D::Spin::zero();
    let mut sum = vec![0.0; d];
    let mut sum2 = vec![vec![0.0; d]; d];
    for step in 0..samples {
        let noise = noise_source(77, step, scale, form);
        let f = pair_force::<D>(&pm, rij, r2, zero_v, zero_w, &noise, 12, 5).random;
        for a in 0..d {
            sum[a] += f[a];
            for b in 0..d {
                sum2[a][b] += f[a] * f[b];
            }
        }
    }
    let s = samples as f64;
    let mut worst: f64 = 0.0;
    for a in 0..d {
        let mean = sum[a] / s;
        let se = (want[a][a] / s).sqrt();
        assert!(mean.abs() < 4.0 * se, "D={d} {form:?}: mean[{a}] = {mean} (se {se})");
        for b in 0..d {
            let got = sum2[a][b] / s;
            let se = ((want[a][a] * want[b][b] + want[a][b] * want[a][b]) / s).sqrt();
            let z = (got - want[a][b]) / se;
            worst = worst.max(z.abs());
            assert!(
                z.abs() < 4.0,
                "D={d} {form:?}: covariance[{a}][{b}] = {got}, want {} ± {se} ({z:.1} standard errors)",
                want[a][b]
            );
        }
    }
    // Along e and across it, as relative numbers for the record.
    let var_par: f64 = (0..d)
        .map(|a| (0..d).map(|b| e[a] * e[b] * sum2[a][b]).sum::<f64>())
        .sum::<f64>()
        / s;
    let trace: f64 = (0..d).map(|a| sum2[a][a]).sum::<f64>() / s;
    let var_perp = (trace - var_par) / (d as f64 - 1.0);
    eprintln!(
        "D={d} {form:?}: <F~·e>²/(2kT f_par/dt) = {:.4}, perpendicular/(2kT f_perp/dt) = {:.4} \
         (relative standard errors {:.4}, {:.4}), worst entry {worst:.2} standard errors",
        var_par / (scale * scale * fpar),
        var_perp / (scale * scale * fperp),
        (2.0 / s).sqrt(),
        (2.0 / (s * (d as f64 - 1.0))).sqrt(),
    );
}

#[test]
fn pair_noise_covariance_matches_fluctuation_dissipation() {
    let samples = 400_000;
    for form in [NoiseForm::Projected, NoiseForm::Matrix] {
        check_noise_covariance::<D3>(Vect([0.25, -0.35, 0.2]), form, samples);
        check_noise_covariance::<D2>(Vect([0.3, -0.45]), form, samples);
    }
}

/// Standard DPD (T_perp = 0): the random force is along e, with variance
/// `2 kT f_par / dt`, `f_par = γ (1 - r)²`, for both noise forms.
#[test]
fn central_pair_noise_is_along_e_with_the_fdt_variance() {
    let (kt, dt, gamma): (f64, f64, f64) = (1.0, 0.04, 4.5);
    let scale = (2.0 * kt / dt).sqrt();
    let rij = Vect([0.25, -0.35, 0.2]);
    let r = rij.dot(rij).sqrt();
    let e = rij * (1.0 / r);
    let want = scale * scale * gamma * (1.0 - r) * (1.0 - r);
    let pm = pair_model(3, kt, Conservative::None, friction(gamma, 0.0));
    assert!(pm.central);
    let z = Vect([0.0; 3]);
    let samples = 200_000u64;
    for form in [NoiseForm::Projected, NoiseForm::Matrix] {
        let (mut s1, mut s2) = (0.0, 0.0);
        for step in 0..samples {
            let noise = noise_source(79, step, scale, form);
            let f = pair_force::<D3>(&pm, rij, r * r, z, z, &noise, 1, 2).random;
            let fe = f.dot(e);
            let perp = f - e * fe;
            assert!(
                perp.norm() <= 1e-12 * (1.0 + f.norm()),
                "{form:?}: {f:?} is not along e"
            );
            s1 += fe;
            s2 += fe * fe;
        }
        let s = samples as f64;
        let (mean, var) = (s1 / s, s2 / s);
        assert!(mean.abs() < 4.0 * (want / s).sqrt(), "{form:?}: mean {mean}");
        let se = want * (2.0 / s).sqrt();
        assert!(
            (var - want).abs() < 4.0 * se,
            "{form:?}: variance {var}, want {want} ± {se}"
        );
    }
}

/// The noise of one pair is uncorrelated with that of the next step and with that of
/// another pair at the same step (a shared particle or not): each correlation
/// coefficient is within 4 standard errors (1/sqrt(samples)) of zero.
#[test]
fn pair_noise_is_white_and_independent_between_pairs() {
    let pm = noise_model(3);
    let scale = (2.0 * KT / 0.01f64).sqrt();
    let rij = Vect([0.25, -0.35, 0.2]);
    let z = Vect([0.0; 3]);
    let samples = 200_000u64;
    for form in [NoiseForm::Projected, NoiseForm::Matrix] {
        let f = |step: u64, i: u32, j: u32| {
            let noise = noise_source(78, step, scale, form);
            pair_force::<D3>(&pm, rij, rij.dot(rij), z, z, &noise, i, j).random
        };
        // (lag, pair a, pair b): next step; a shared particle; disjoint pairs.
        let cases = [
            (1u64, (3u32, 4u32), (3u32, 4u32)),
            (0, (3, 4), (3, 5)),
            (0, (3, 4), (6, 7)),
        ];
        for (lag, (i, j), (k, l)) in cases {
            let mut c = [[0.0f64; 3]; 3];
            let (mut va, mut vb) = ([0.0f64; 3], [0.0f64; 3]);
            for s in 0..samples {
                let (a, b) = (f(2 * s, i, j), f(2 * s + lag, k, l));
                for p in 0..3 {
                    va[p] += a[p] * a[p];
                    vb[p] += b[p] * b[p];
                    for q in 0..3 {
                        c[p][q] += a[p] * b[q];
                    }
                }
            }
            let se = 1.0 / (samples as f64).sqrt();
            for p in 0..3 {
                for q in 0..3 {
                    let rho = c[p][q] / (va[p] * vb[q]).sqrt();
                    assert!(
                        rho.abs() < 4.0 * se,
                        "{form:?} lag {lag}, pairs ({i},{j}) ({k},{l}): correlation[{p}][{q}] = {rho} (se {se})"
                    );
                }
            }
        }
    }
}

/// Standard normal probability of `[a, b]` (infinite ends allowed), by Simpson's rule
/// on the density (1e-12 accurate; std has no erf).
fn normal_probability(a: f64, b: f64) -> f64 {
    let (a, b) = (a.max(-12.0), b.min(12.0));
    let n = 4000;
    let h = (b - a) / n as f64;
    let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let mut s = phi(a) + phi(b);
    for k in 1..n {
        s += phi(a + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

/// Bin edges, in standard deviations, of the histogram test.
const EDGES: [f64; 11] = [
    f64::NEG_INFINITY,
    -2.0,
    -1.5,
    -1.0,
    -0.5,
    0.0,
    0.5,
    1.0,
    1.5,
    2.0,
    f64::INFINITY,
];

/// One set of Gaussian components (velocities or spins, in units of the expected
/// standard deviation), snapshot by snapshot.
#[derive(Default)]
struct Moments {
    snapshots: Vec<Vec<f64>>,
}

impl Moments {
    fn add(&mut self, xs: Vec<f64>) {
        self.snapshots.push(xs);
    }

    fn moment(&self, p: i32) -> Vec<f64> {
        self.snapshots
            .iter()
            .map(|xs| xs.iter().map(|x| x.powi(p)).sum::<f64>() / xs.len() as f64)
            .collect()
    }

    /// The kurtosis `<x⁴>/<x²>²` over the whole run and its standard error (delta
    /// method on the per-snapshot series, block-averaged).
    fn kurtosis(&self) -> (f64, f64) {
        let (s2, s4) = (self.moment(2), self.moment(4));
        let (m2, m4) = (mean(&s2), mean(&s4));
        let k = m4 / (m2 * m2);
        let y: Vec<f64> = s2
            .iter()
            .zip(&s4)
            .map(|(a, b)| b / (m2 * m2) - 2.0 * m4 * a / (m2 * m2 * m2))
            .collect();
        (k, block_average(&y).stderr)
    }

    /// Per bin of x/sqrt(<x²>): the observed fraction with its standard error, and the
    /// Gaussian fraction. Scaled by the run's own variance, so that this tests the
    /// shape alone (the variance is the temperature, tested on its own).
    fn histogram(&self) -> Vec<(Estimate, f64)> {
        let scale = 1.0 / mean(&self.moment(2)).sqrt();
        let nb = EDGES.len() - 1;
        let fractions: Vec<Vec<f64>> = self
            .snapshots
            .iter()
            .map(|xs| {
                let mut counts = vec![0.0; nb];
                for &x in xs {
                    let k = EDGES.iter().rposition(|&e| e <= x * scale).unwrap();
                    counts[k] += 1.0 / xs.len() as f64;
                }
                counts
            })
            .collect();
        (0..nb)
            .map(|k| {
                let series: Vec<f64> = fractions.iter().map(|b| b[k]).collect();
                (block_average(&series), normal_probability(EDGES[k], EDGES[k + 1]))
            })
            .collect()
    }
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// What an equilibrium run measured.
struct Equilibrium {
    label: String,
    temperature: Estimate,
    spin_temperature: Estimate,
    velocities: Moments,
    spins: Moments,
}

/// The fluid particle model of docs/model.md §2 "checked end to end" (a = 25,
/// γ_par = γ_perp = 4.5 with weights (1 - r)², m = 1, I = 0.1, kT = 1) in a periodic
/// box, equilibrated for 2 time units and sampled every 0.02 for `t_run`.
#[allow(clippy::too_many_arguments)]
fn equilibrium<D: Dim>(
    lengths: D::Vector,
    density: f64,
    timestep: f64,
    lambda: f64,
    form: NoiseForm,
    t_run: f64,
    seed: u64,
) -> Equilibrium {
    let (kt, inertia) = (1.0, 0.1);
    let model = fpm_model(D::D, kt, density, 25.0, 4.5, Some(inertia));
    let b = SimBox::<D>::new(lengths, [true; 3]);
    let n = (b.volume() * density).round() as usize;
    let p = random_particles(&model, &b, &[n], seed);
    let mut sim = Simulation::new(model, b, p, settings(timestep, lambda, form, seed));
    let start = std::time::Instant::now();
    sim.run((2.0 / timestep).round() as u64).unwrap();
    let every = (0.02 / timestep).round() as u64;
    let samples = (t_run / (every as f64 * timestep)).round() as usize;
    let (mut t, mut tr) = (vec![], vec![]);
    let (mut vel, mut spin) = (Moments::default(), Moments::default());
    let (sv, sw) = ((kt / 1.0f64).sqrt(), (kt / inertia).sqrt());
    for _ in 0..samples {
        sim.run(every).unwrap();
        let th = sim.thermo();
        t.push(th.temperature);
        tr.push(th.spin_temperature);
        let xs: Vec<f64> = sim
            .particles
            .velocities
            .iter()
            .flat_map(|v| (0..D::D).map(move |k| v[k] / sv))
            .collect();
        vel.add(xs);
        let ws: Vec<f64> = sim
            .particles
            .spins
            .iter()
            .flat_map(|w| (0..D::SPIN_DOF).map(move |k| w[k] / sw))
            .collect();
        spin.add(ws);
    }
    let label = format!(
        "D={} N={n} dt={timestep} λ={lambda} {form:?}, {samples} samples over t = {t_run} ({:.1} s)",
        D::D,
        start.elapsed().as_secs_f64()
    );
    Equilibrium {
        label,
        temperature: block_average(&t),
        spin_temperature: block_average(&tr),
        velocities: vel,
        spins: spin,
    }
}

// dt = 0.005, where the O(dt) bias of the integrator is below the standard errors of
// these runs (about 0.005). Measured with the same code and runs 4 to 20 times longer
// (independent seeds, t = 200 to 500 in all per point, block-averaged errors whose
// scatter between seeds matches them, χ²/dof ≈ 1):
//   3D, λ = 0.5, projected noise: T = 1.0029 ± 0.0011, T_rot = 1.0012 ± 0.0012
//     (docs/model.md quotes 1.003 and 1.000 at this step);
//   2D, λ = 0.65, matrix noise:   T = 0.9972 ± 0.0013, T_rot = 0.9962 ± 0.0019.
// So the tolerance is 4 standard errors around kT, with no allowance for the bias.
fn equilibrium_3d() -> &'static Equilibrium {
    static RUN: OnceLock<Equilibrium> = OnceLock::new();
    RUN.get_or_init(|| equilibrium::<D3>(Vect([5.0, 5.0, 5.0]), 3.0, 0.005, 0.5, NoiseForm::Projected, 24.0, 101))
}

// 2D with the literal (matrix) noise and λ = 0.65, so that the whole path of the other
// integrator variant is checked too.
fn equilibrium_2d() -> &'static Equilibrium {
    static RUN: OnceLock<Equilibrium> = OnceLock::new();
    RUN.get_or_init(|| equilibrium::<D2>(Vect([10.0, 10.0]), 4.0, 0.005, 0.65, NoiseForm::Matrix, 36.0, 102))
}

fn check_equipartition(eq: &Equilibrium) {
    let kt = 1.0;
    let (t, tr) = (eq.temperature, eq.spin_temperature);
    eprintln!(
        "{}: T = {:.4} ± {:.4}, T_rot = {:.4} ± {:.4}",
        eq.label, t.mean, t.stderr, tr.mean, tr.stderr
    );
    assert!(
        t.stderr < 0.01 && tr.stderr < 0.01,
        "{}: the run is too short to test anything",
        eq.label
    );
    assert!(
        (t.mean - kt).abs() < 4.0 * t.stderr,
        "{}: T = {} ± {}",
        eq.label,
        t.mean,
        t.stderr
    );
    assert!(
        (tr.mean - kt).abs() < 4.0 * tr.stderr,
        "{}: T_rot = {} ± {}",
        eq.label,
        tr.mean,
        tr.stderr
    );
}

fn check_gaussian(eq: &Equilibrium) {
    for (name, m) in [("velocity", &eq.velocities), ("spin", &eq.spins)] {
        let (k, se) = m.kurtosis();
        let hist = m.histogram();
        let z: Vec<f64> = hist.iter().map(|(e, p)| (e.mean - p) / e.stderr).collect();
        let chi2: f64 = z.iter().map(|x| x * x).sum();
        eprintln!(
            "{}: {name} <x⁴>/<x²>² = {k:.4} ± {se:.4}; histogram z-scores {:.1?} (Σz² = {chi2:.1}, {} bins)",
            eq.label,
            z,
            z.len()
        );
        assert!(
            se < 0.05,
            "{}: {name} kurtosis error {se} too large to test anything",
            eq.label
        );
        assert!((k - 3.0).abs() < 4.0 * se, "{}: {name} kurtosis {k} ± {se}", eq.label);
        for (b, (e, p)) in hist.iter().enumerate() {
            assert!(
                (e.mean - p).abs() < 4.0 * e.stderr,
                "{}: {name} bin {b} [{}, {}): fraction {} ± {}, Gaussian {p}",
                eq.label,
                EDGES[b],
                EDGES[b + 1],
                e.mean,
                e.stderr
            );
        }
    }
}

#[test]
fn equipartition_3d() {
    check_equipartition(equilibrium_3d());
}

#[test]
fn equipartition_2d() {
    check_equipartition(equilibrium_2d());
}

#[test]
fn velocities_and_spins_are_gaussian_3d() {
    check_gaussian(equilibrium_3d());
}

#[test]
fn velocities_and_spins_are_gaussian_2d() {
    check_gaussian(equilibrium_2d());
}

#[test]
fn normal_probabilities_are_right() {
    // Φ(1) - Φ(-1) = erf(1/√2), Φ(2) - Φ(-2) = erf(√2).
    assert!((normal_probability(-1.0, 1.0) - 0.682_689_492_137_086).abs() < 1e-12);
    assert!((normal_probability(-2.0, 2.0) - 0.954_499_736_103_642).abs() < 1e-12);
    assert!((normal_probability(f64::NEG_INFINITY, f64::INFINITY) - 1.0).abs() < 1e-12);
}
