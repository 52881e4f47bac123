use crate::{within_4_sigma, Gen};
use fpmd_analysis::correlation::{Autocorrelation, CorrelationSettings};
use fpmd_core::math::{Dim, Vect, D2, D3};

/// The exact trapezoid integral over lags 0..=max_lag of φ^l, times Δ.
fn trapezoid_geometric(phi: f64, max_lag: usize, interval: f64) -> f64 {
    let s: f64 = (0..=max_lag).map(|l| phi.powi(l as i32)).sum();
    interval * (s - 0.5 * (1.0 + phi.powi(max_lag as i32)))
}

/// Velocities as independent Ornstein–Uhlenbeck processes, updated exactly:
/// v' = φ v + sqrt(kT/m (1 - φ²)) ξ with φ = exp(-γ Δ). Then
/// ⟨v(0)·v(t)⟩ = d (kT/m) exp(-γ t) and D = kT/(m γ).
#[test]
fn ornstein_uhlenbeck_velocity_gives_exponential_acf_and_diffusion() {
    let mut gen = Gen::new(21);
    let (n, samples, max_lag) = (100, 20_000, 80);
    let (gamma, interval, kt_over_m): (f64, f64, f64) = (1.0, 0.1, 1.3);
    let phi = (-gamma * interval).exp();
    let kick = (kt_over_m * (1.0 - phi * phi)).sqrt();
    let mut v: Vec<Vect<3>> = (0..n)
        .map(|_| Vect([gen.normal(), gen.normal(), gen.normal()]) * kt_over_m.sqrt())
        .collect();
    let mut vacf = Autocorrelation::<<D3 as Dim>::Vector>::new(
        n,
        CorrelationSettings {
            max_lag,
            origin_every: 1,
            interval,
        },
    )
    .unwrap();
    for _ in 0..samples {
        vacf.sample(&v);
        for x in v.iter_mut() {
            *x = *x * phi + Vect([gen.normal(), gen.normal(), gen.normal()]) * kick;
        }
    }
    let c = vacf.finish();
    within_4_sigma("C(0)", c.function[0], 3.0 * kt_over_m);
    for l in 1..=max_lag {
        within_4_sigma(&format!("c(t) at lag {l}"), c.normalized[l], phi.powi(l as i32));
    }
    let tau = 1.0 / gamma;
    within_4_sigma("fitted decay time", c.fitted_decay_time, tau);
    within_4_sigma(
        "integral decay time",
        c.decay_time,
        trapezoid_geometric(phi, max_lag, interval),
    );
    within_4_sigma("integral decay time (continuum)", c.decay_time, tau);
    within_4_sigma("D from the VACF", c.self_diffusion(), kt_over_m / gamma);
    // The error bar is a real one: about 1 % here, not 0 and not 20 %.
    let rel = c.self_diffusion().stderr / c.self_diffusion().mean;
    assert!(rel > 0.002 && rel < 0.05, "relative error of D: {rel}");
    // The running integral reaches the integral.
    assert_eq!(c.running_integral[max_lag].mean, c.integral.mean);
    let mut csv = Vec::new();
    c.write_csv(&mut csv).unwrap();
    let text = String::from_utf8(csv).unwrap();
    assert!(text.starts_with("t,C,C_err,normalized,normalized_err,integral,integral_err\n0,"));
    assert_eq!(text.lines().count(), max_lag + 2);
}

/// The spin in 2D is one component: its autocorrelation, with origins every 3 samples.
#[test]
fn spin_autocorrelation_2d_with_sparse_origins() {
    let mut gen = Gen::new(22);
    let (n, samples, max_lag) = (200, 12_000, 40);
    let (rate, interval): (f64, f64) = (2.0, 0.05);
    let phi = (-rate * interval).exp();
    let kick = (1.0 - phi * phi).sqrt();
    let mut w: Vec<Vect<1>> = (0..n).map(|_| Vect([gen.normal()])).collect();
    let mut acf = Autocorrelation::<<D2 as Dim>::Spin>::new(
        n,
        CorrelationSettings {
            max_lag,
            origin_every: 3,
            interval,
        },
    )
    .unwrap();
    for _ in 0..samples {
        acf.sample(&w);
        for x in w.iter_mut() {
            *x = *x * phi + Vect([gen.normal()]) * kick;
        }
    }
    let c = acf.finish();
    assert_eq!(c.components, 1);
    within_4_sigma("spin C(0)", c.function[0], 1.0);
    within_4_sigma("spin fitted decay", c.fitted_decay_time, 1.0 / rate);
    within_4_sigma(
        "spin integral decay",
        c.decay_time,
        trapezoid_geometric(phi, max_lag, interval),
    );
}
