use crate::{within_4_sigma, Gen};
use fpmd_analysis::correlation::CorrelationSettings;
use fpmd_analysis::msd::Msd;
use fpmd_core::math::{Vect, D2, D3};

/// A Gaussian random walk with ⟨Δx²⟩ = 2 D Δ per component: MSD = 2 d D t.
#[test]
fn random_walk_gives_its_diffusion_coefficient() {
    let mut gen = Gen::new(31);
    let (n, samples, max_lag) = (200, 5000, 50);
    let (diffusion, interval): (f64, f64) = (0.5, 0.1);
    let step = (2.0 * diffusion * interval).sqrt();
    // Unwrapped positions start anywhere; only displacements matter.
    let mut r: Vec<Vect<3>> = (0..n).map(|i| Vect([i as f64, 0.0, -3.0])).collect();
    let mut msd = Msd::<D3>::new(
        n,
        CorrelationSettings {
            max_lag,
            origin_every: 5,
            interval,
        },
    )
    .unwrap();
    for _ in 0..samples {
        msd.sample(&r);
        for x in r.iter_mut() {
            *x += Vect([gen.normal(), gen.normal(), gen.normal()]) * step;
        }
    }
    let m = msd.finish();
    assert_eq!(m.msd[0].mean, 0.0);
    for l in [1, 10, 25, 50] {
        within_4_sigma(
            &format!("MSD at lag {l}"),
            m.msd[l],
            6.0 * diffusion * l as f64 * interval,
        );
    }
    let fit = m.diffusion(None).unwrap();
    assert_eq!(fit.lags, (25, 50));
    within_4_sigma("D from the MSD", fit.coefficient, diffusion);
    within_4_sigma("MSD intercept", fit.intercept, 0.0);
    let rel = fit.coefficient.stderr / diffusion;
    assert!(rel > 0.002 && rel < 0.05, "relative error of D: {rel}");
    let window = m.diffusion(Some(5..=20)).unwrap();
    within_4_sigma("D from lags 5..=20", window.coefficient, diffusion);
    assert!(m.diffusion(Some(10..=60)).is_err());
}

/// In 2D the slope is 4 D.
#[test]
fn random_walk_2d() {
    let mut gen = Gen::new(32);
    let (n, samples, max_lag) = (300, 3000, 20);
    let (diffusion, interval): (f64, f64) = (2.0, 0.01);
    let step = (2.0 * diffusion * interval).sqrt();
    let mut r = vec![Vect([0.0, 0.0]); n];
    let mut msd = Msd::<D2>::new(
        n,
        CorrelationSettings {
            max_lag,
            origin_every: 2,
            interval,
        },
    )
    .unwrap();
    for _ in 0..samples {
        msd.sample(&r);
        for x in r.iter_mut() {
            *x += Vect([gen.normal(), gen.normal()]) * step;
        }
    }
    within_4_sigma("D 2D", msd.finish().diffusion(None).unwrap().coefficient, diffusion);
}
