use crate::{within_4_sigma, Gen};
use fpmd_analysis::fit::fit_line;
use fpmd_analysis::profile::{Masses, Profile, ProfileSample, ProfileSettings};
use fpmd_analysis::split_estimates;
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Vect, D2, D3};

/// Uniform positions, v_x = γ̇ (y - L/2) + thermal noise at k_B T for two masses:
/// the profile must give back the slope, the temperature in every slab, the density.
/// About 30 particles per slab, so that a wrong count of degrees of freedom (D N_b
/// instead of D (N_b - 1)) would be 10 σ off.
#[test]
fn linear_flow_with_thermal_noise_gives_slope_temperature_and_density() {
    let mut gen = Gen::new(11);
    let l = 10.0;
    let sim_box = SimBox::<D3>::new(Vect([l, l, l]), [true; 3]);
    let (n, samples, nbins) = (300, 2000, 10);
    let (kt, rate) = (1.5, 0.1);
    let masses: [f64; 2] = [1.0, 2.0];
    let types: Vec<u32> = (0..n).map(|i| (i % 2) as u32).collect();
    let mut profile = Profile::<D3>::new(ProfileSettings {
        axis: 1,
        nbins,
        stress: true,
    })
    .unwrap();
    let ones = vec![1.0; n];
    for _ in 0..samples {
        let mut positions = Vec::with_capacity(n);
        let mut velocities = Vec::with_capacity(n);
        let mut spins = Vec::with_capacity(n);
        for i in 0..n {
            let r = Vect([gen.uniform() * l, gen.uniform() * l, gen.uniform() * l]);
            let s = (kt / masses[types[i] as usize]).sqrt();
            let v = Vect([
                rate * (r[1] - 0.5 * l) + s * gen.normal(),
                s * gen.normal(),
                s * gen.normal(),
            ]);
            positions.push(r);
            velocities.push(v);
            spins.push(Vect([gen.normal(), gen.normal(), gen.normal()]));
        }
        profile.sample(
            &sim_box,
            &ProfileSample {
                positions: &positions,
                velocities: &velocities,
                spins: &spins,
                masses: Masses::ByType {
                    types: &types,
                    masses: &masses,
                },
                stress: Some(&ones),
            },
        );
    }
    let p = profile.finish();
    assert_eq!(p.samples, samples);
    assert_eq!(p.centres.len(), nbins);
    assert!((p.centres[0] - 0.5).abs() < 1e-12 && (p.centres[9] - 9.5).abs() < 1e-12);

    let (v, err) = split_estimates(&p.velocity[0]);
    let line = fit_line(&p.centres, &v, &err).unwrap();
    within_4_sigma("shear rate", line.slope, rate);
    within_4_sigma("intercept", line.intercept, -0.5 * l * rate);
    assert!(line.chi2_per_dof < 3.0, "chi2/dof {}", line.chi2_per_dof);

    let rho = n as f64 / sim_box.volume();
    for b in 0..nbins {
        within_4_sigma("temperature", p.temperature[b], kt);
        within_4_sigma("density", p.density[b], rho);
        within_4_sigma("v_y", p.velocity[1][b], 0.0);
        within_4_sigma("v_z", p.velocity[2][b], 0.0);
        for k in 0..3 {
            within_4_sigma("spin", p.spin[k][b], 0.0);
        }
        // A unit stress per particle divided by the slab volume is the number density.
        assert_eq!(p.stress.as_ref().unwrap()[b].mean, p.density[b].mean);
    }
    // Errors are about right, not just large: the temperature error of a slab is close
    // to that of Σ m |v - u|² over ~3 (N_b - 1) × samples Gaussian degrees of freedom.
    let dof = 3.0 * (n as f64 / nbins as f64 - 1.0) * samples as f64;
    let expected = kt * (2.0 / dof).sqrt();
    let e = p.temperature[4].stderr;
    assert!(e > 0.7 * expected && e < 1.6 * expected, "T error {e} vs {expected}");
}

/// The stress of a slab is Σ s_i over its particles divided by the slab volume, in 2D,
/// with the spin a single (z) component; and the CSV has one row per slab.
#[test]
fn stress_is_divided_by_the_slab_volume_2d() {
    let sim_box = SimBox::<D2>::new(Vect([4.0, 2.0]), [true; 3]);
    let mut profile = Profile::<D2>::new(ProfileSettings {
        axis: 0,
        nbins: 4,
        stress: true,
    })
    .unwrap();
    // Slab 0 (x in [0,1)): two particles; slab 2: one, with an image outside the box.
    let positions = [Vect([0.25, 0.5]), Vect([0.75, 1.5]), Vect([2.5 + 4.0, 1.0])];
    let velocities = [Vect([1.0, 0.0]), Vect([3.0, 2.0]), Vect([-1.0, 0.5])];
    let spins = [Vect([0.5]), Vect([1.5]), Vect([-2.0])];
    let stress = [0.3, 0.9, -0.6];
    for _ in 0..3 {
        profile.sample(
            &sim_box,
            &ProfileSample {
                positions: &positions,
                velocities: &velocities,
                spins: &spins,
                masses: Masses::PerParticle(&[1.0, 1.0, 2.0]),
                stress: Some(&stress),
            },
        );
    }
    let p = profile.finish();
    let slab_volume = 2.0;
    let st = p.stress.as_ref().unwrap();
    assert!((st[0].mean - 1.2 / slab_volume).abs() < 1e-15);
    assert_eq!(st[1].mean, 0.0);
    assert!((st[2].mean + 0.6 / slab_volume).abs() < 1e-15);
    assert!((p.density[0].mean - 1.0).abs() < 1e-15);
    assert!((p.velocity[0][0].mean - 2.0).abs() < 1e-15);
    assert!((p.velocity[1][2].mean - 0.5).abs() < 1e-15);
    assert_eq!(p.spin.len(), 1);
    assert!((p.spin[0][0].mean - 1.0).abs() < 1e-15);
    // Two particles, relative velocities (∓1, ∓1): Σ m |v - u|² = 4 over 2 (2 - 1) dof.
    assert!((p.temperature[0].mean - 2.0).abs() < 1e-15);
    assert!(p.temperature[2].mean.is_nan(), "one particle has no temperature");
    let mut csv = Vec::new();
    p.write_csv(&mut csv).unwrap();
    let text = String::from_utf8(csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "x,density,density_err,v_x,v_x_err,v_y,v_y_err,omega_z,omega_z_err,temperature,temperature_err,stress,stress_err"
    );
    assert_eq!(lines.len(), 5);
    assert!(lines[1].starts_with("0.5,1,"));
}
