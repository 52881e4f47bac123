use crate::{within_4_sigma, Gen};
use fpmd_analysis::fit::{fit_line, fit_periodic_poiseuille, poiseuille_shape, PoiseuilleSettings};

fn settings(offset: bool, slip: bool) -> PoiseuilleSettings {
    PoiseuilleSettings {
        length: 20.0,
        mass_density: 3.0,
        acceleration: 0.05,
        offset,
        slip,
        exclude: 0.0,
    }
}

/// Slab centres, the exact profile for η and noisy data with varying error bars.
fn synthetic(gen: &mut Gen, s: &PoiseuilleSettings, eta: f64, offset: f64, slip: f64) -> [Vec<f64>; 3] {
    let nbins = 40;
    let a = s.mass_density * s.acceleration / (2.0 * eta);
    let y: Vec<f64> = (0..nbins).map(|b| (b as f64 + 0.5) * s.length / nbins as f64).collect();
    let err: Vec<f64> = (0..nbins).map(|b| 0.01 + 0.02 * (b % 3) as f64).collect();
    let v = y
        .iter()
        .zip(&err)
        .map(|(&y, &e)| {
            let step = if y < 0.5 * s.length { 1.0 } else { -1.0 };
            a * poiseuille_shape(y, s.length) + offset + slip * step + e * gen.normal()
        })
        .collect();
    [y, v, err]
}

#[test]
fn noisy_periodic_poiseuille_profile_gives_the_viscosity() {
    let mut gen = Gen::new(61);
    let s = settings(false, false);
    let eta = 1.7;
    let mut chi2 = 0.0;
    let trials = 20;
    for trial in 0..trials {
        let [y, v, err] = synthetic(&mut gen, &s, eta, 0.0, 0.0);
        let fit = fit_periodic_poiseuille(&y, &v, &err, &s).unwrap();
        if trial == 0 {
            within_4_sigma("Poiseuille η", fit.viscosity, eta);
            assert_eq!(fit.dof, 39);
            assert!(
                fit.chi2_per_dof > 0.3 && fit.chi2_per_dof < 2.0,
                "χ²/dof {}",
                fit.chi2_per_dof
            );
            let rel = fit.viscosity.stderr / eta;
            assert!(rel > 1e-4 && rel < 0.05, "relative error {rel}");
            assert!((fit.velocity(5.0) - 1.5 * 0.05 / eta * 25.0).abs() < 0.05);
        }
        chi2 += fit.chi2_per_dof;
    }
    // Averaged over trials χ²/dof is 1 within 1 ± 3 sqrt(2/(39 × 20)).
    let chi2 = chi2 / trials as f64;
    assert!((chi2 - 1.0).abs() < 0.16, "mean χ²/dof {chi2}");
}

#[test]
fn offset_and_slip_are_fitted_when_asked() {
    let mut gen = Gen::new(62);
    let s = settings(true, true);
    let [y, v, err] = synthetic(&mut gen, &s, 0.9, 0.05, -0.03);
    let fit = fit_periodic_poiseuille(&y, &v, &err, &s).unwrap();
    within_4_sigma("η", fit.viscosity, 0.9);
    within_4_sigma("offset", fit.offset.unwrap(), 0.05);
    within_4_sigma("slip", fit.slip.unwrap(), -0.03);
    // Leaving out slabs near the planes keeps the answer and loses degrees of freedom.
    let mut s2 = s.clone();
    s2.exclude = 1.0;
    let fit2 = fit_periodic_poiseuille(&y, &v, &err, &s2).unwrap();
    assert_eq!(fit2.dof, 40 - 8 - 3);
    within_4_sigma("η excluded", fit2.viscosity, 0.9);
}

#[test]
fn noisy_linear_profile_gives_the_shear_rate() {
    let mut gen = Gen::new(63);
    let y: Vec<f64> = (0..20).map(|b| b as f64 + 0.5).collect();
    let err = vec![0.02; 20];
    let v: Vec<f64> = y.iter().map(|y| 0.3 * (y - 10.0) + 0.02 * gen.normal()).collect();
    let f = fit_line(&y, &v, &err).unwrap();
    within_4_sigma("slope", f.slope, 0.3);
    within_4_sigma("intercept", f.intercept, -3.0);
    assert!(f.chi2_per_dof > 0.2 && f.chi2_per_dof < 2.5);
}
