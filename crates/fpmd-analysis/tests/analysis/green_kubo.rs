use crate::{within_4_sigma, Gen};
use fpmd_analysis::green_kubo::{GreenKubo, GreenKuboSettings, ShearComponents};
use fpmd_core::math::{D2, D3};

/// An exact stationary AR(1) (discrete Ornstein–Uhlenbeck) series of variance σ².
struct Ou {
    x: f64,
    phi: f64,
    kick: f64,
}

impl Ou {
    fn new(gen: &mut Gen, variance: f64, phi: f64) -> Self {
        Ou {
            x: variance.sqrt() * gen.normal(),
            phi,
            kick: (variance * (1.0 - phi * phi)).sqrt(),
        }
    }
    fn next(&mut self, gen: &mut Gen) -> f64 {
        let x = self.x;
        self.x = self.phi * self.x + self.kick * gen.normal();
        x
    }
}

/// `∫_0^{t_max} ⟨s(0)s(t)⟩ dt` on the grid for s = OU(σ², φ) + white noise of
/// autocorrelation Q δ(t) (variance Q/Δ per sample): the trapezoid of σ² φ^l plus the
/// half delta Q/2.
fn expected_integral(variance: f64, phi: f64, white: f64, max_lag: usize, dt: f64) -> f64 {
    let s: f64 = (0..=max_lag).map(|l| phi.powi(l as i32)).sum::<f64>() - 0.5 * (1.0 + phi.powi(max_lag as i32));
    variance * dt * s + 0.5 * white
}

fn settings(components: ShearComponents, max_lag: usize, dt: f64) -> GreenKuboSettings {
    GreenKuboSettings {
        volume: 2.0,
        kt: 0.5,
        timestep: dt,
        sample_every: 1,
        max_lag,
        components,
        includes_random_stress: true,
    }
}

/// 3D: three independent off-diagonal components, each an OU part plus a white part,
/// plus an antisymmetric part that the symmetric channels must not see and the
/// rotational channels must (white, variance 25). The white part's
/// share is the half delta at lag 0: this fails if lag 0 gets the weight Δ or 0.
#[test]
fn ou_plus_white_noise_stress_gives_the_known_viscosity() {
    let mut gen = Gen::new(41);
    let (dt, samples, max_lag): (f64, usize, usize) = (0.01, 200_000, 60);
    let (variance, tau, white) = (1.0, 0.05, 0.1);
    let phi = (-dt / tau).exp();
    let mut ou: Vec<Ou> = (0..3).map(|_| Ou::new(&mut gen, variance, phi)).collect();
    let s = settings(ShearComponents::OffDiagonal, max_lag, dt);
    let factor = s.volume / s.kt;
    let mut gk = GreenKubo::<D3>::new(s).unwrap();
    let white_sd = (white / dt).sqrt();
    for _ in 0..samples {
        let mut p = [[0.0; 3]; 3];
        let mut k = 0;
        for a in 0..3 {
            p[a][a] = 3.0 + gen.normal();
            for b in a + 1..3 {
                let sym = ou[k].next(&mut gen) + white_sd * gen.normal();
                let anti = 5.0 * gen.normal();
                p[a][b] = sym + anti;
                p[b][a] = sym - anti;
                k += 1;
            }
        }
        // Given as two parts, summed inside.
        let kinetic = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        for a in 0..3 {
            p[a][a] -= 1.0;
        }
        gk.sample_parts(&[&kinetic, &p]);
    }
    let r = gk.finish();
    let eta = factor * expected_integral(variance, phi, white, max_lag, dt);
    within_4_sigma("η", r.viscosity, eta);
    // The white part is half of η here: its half delta is checked, not hidden.
    let eta_ou = factor * expected_integral(variance, phi, 0.0, max_lag, dt);
    assert!((r.viscosity.mean - eta_ou) / r.viscosity.stderr > 20.0);
    assert!(r.viscosity.stderr / eta < 0.05);
    // Lag 0 of the autocorrelation is σ² + Q/Δ; η(t) starts with the half delta.
    within_4_sigma("C(0)", r.stress_autocorrelation.function[0], variance + white / dt);
    within_4_sigma(
        "η(Δ)",
        r.running_viscosity[1],
        factor * (0.5 * dt * (variance * (1.0 + phi)) + 0.5 * white),
    );
    let mut csv = Vec::new();
    r.write_csv(&mut csv).unwrap();
    let text = String::from_utf8(csv).unwrap();
    assert!(text.starts_with("t,acf,acf_err,eta,eta_err,eta_r,eta_r_err,eta_flow,eta_flow_err\n0,"));
    // The antisymmetric part, white with variance 25 per sample: its integral is the
    // half delta 25 Δ/2, and the flow sees η + η_r.
    let rot = r.rotational.as_ref().expect("the rotational part is measured");
    let eta_r = factor * 0.5 * dt * 25.0;
    within_4_sigma("η_r", rot.viscosity, eta_r);
    within_4_sigma("η + η_r", rot.flow_viscosity, eta + eta_r);
    assert_eq!(text.lines().count(), max_lag + 2);
}

/// 2D with the traceless average: P_xy and (P_xx - P_yy)/2 carry the same
/// correlation; an isotropic pressure fluctuation must drop out.
#[test]
fn traceless_average_in_2d() {
    let mut gen = Gen::new(42);
    let (dt, samples, max_lag): (f64, usize, usize) = (0.02, 100_000, 50);
    let (variance, tau) = (0.7, 0.1);
    let phi = (-dt / tau).exp();
    let mut xy = Ou::new(&mut gen, variance, phi);
    let mut diff = Ou::new(&mut gen, variance, phi);
    let mut pressure = Ou::new(&mut gen, 4.0, phi);
    let s = settings(ShearComponents::Traceless, max_lag, dt);
    let factor = s.volume / s.kt;
    let mut gk = GreenKubo::<D2>::new(s).unwrap();
    for _ in 0..samples {
        let (a, b, p0) = (xy.next(&mut gen), diff.next(&mut gen), 10.0 + pressure.next(&mut gen));
        gk.sample(&[[p0 + b, a, 0.0], [a, p0 - b, 0.0], [0.0, 0.0, 0.0]]);
    }
    let r = gk.finish();
    within_4_sigma(
        "η traceless",
        r.viscosity,
        factor * expected_integral(variance, phi, 0.0, max_lag, dt),
    );
}

/// The white random stress needs every step: anything else is refused.
#[test]
fn sparse_sampling_of_the_random_stress_is_refused() {
    let mut s = settings(ShearComponents::OffDiagonal, 10, 0.01);
    s.sample_every = 10;
    let e = GreenKubo::<D3>::new(s.clone()).err().unwrap();
    assert!(e.0.contains("sample_every = 10"), "{e}");
    s.includes_random_stress = false;
    assert!(GreenKubo::<D3>::new(s).is_ok());
}
