//! Flow: Lees–Edwards shear and the periodic Poiseuille set-up, run end to end.
//!
//! * Under steady shear `v_x = γ̇ y` the velocity profile is linear with slope γ̇ and,
//!   with no external torque, the mean spin is half the vorticity:
//!   `⟨ω_z⟩ = -γ̇/2` (docs/model.md §6).
//! * Sheared runs resume bit for bit and do not depend on the thread count.
//!
//! Statistical checks use block averages (fixed seeds) and 4 standard errors.

mod common;

use common::*;
use fpmd_core::math::{Vect, D2, D3};
use fpmd_core::prelude::*;
use fpmd_core::stats::block_average;

fn pair_split() -> Integrator {
    Integrator::PairSplit {
        order: SplitOrder::Symmetric,
        substeps: 1,
    }
}

/// A 2D FPM fluid with spin (I = 0.1, γ_par = γ_perp = 4.5, a = 25, ρ = 4) in a
/// 48 × 6 box sheared at γ̇ = 0.4: over the last steps, the slope of v_x(y) from a
/// least-squares line through 12 bins, and the mean spin, per sample; then the block
/// averages of both against γ̇ and -γ̇/2.
///
/// The box is short along y on purpose: the slowest shear mode relaxes in about
/// L_y²/(4π² ν) (ν = η/ρ ≈ 0.25), 3.6 time units here, so the 3000 sampled steps
/// span about 16 of them and the block error is trustworthy. In a 24 × 24 box that
/// time is 58 units, longer than the run, and the error bar came out ten times too
/// small.
#[test]
fn steady_shear_has_a_linear_profile_and_spin_at_half_the_vorticity() {
    let rate = 0.4;
    let model = fpm_model(2, 1.0, 4.0, 25.0, 4.5, Some(0.1));
    let b = SimBox::<D2>::new(Vect([48.0, 6.0]), [true; 3]).sheared(rate);
    let n = (48.0 * 6.0 * 4.0) as usize;
    let p = random_particles(&model, &b, &[n], 71);
    let mut set = settings(0.02, 0.5, NoiseForm::Projected, 71);
    set.integrator = pair_split();
    let mut sim = Simulation::new(model, b, p, set);
    sim.run(300).unwrap();
    let bins = 12;
    let (mut slopes, mut spins, mut temps) = (vec![], vec![], vec![]);
    for _ in 0..600 {
        sim.run(5).unwrap();
        temps.push(sim.thermo().temperature);
        let ly = sim.sim_box.lengths[1];
        let (mut sum, mut count) = (vec![0.0; bins], vec![0.0; bins]);
        let mut spin = 0.0;
        for (x, (v, w)) in sim
            .particles
            .positions
            .iter()
            .zip(sim.particles.velocities.iter().zip(&sim.particles.spins))
        {
            let k = ((x[1] / ly * bins as f64) as usize).min(bins - 1);
            sum[k] += v[0];
            count[k] += 1.0;
            spin += w[0];
        }
        // Least-squares slope of the bin means against the bin centres.
        let ys: Vec<f64> = (0..bins).map(|k| (k as f64 + 0.5) * ly / bins as f64).collect();
        let vs: Vec<f64> = (0..bins).map(|k| sum[k] / count[k]).collect();
        let (my, mv) = (
            ys.iter().sum::<f64>() / bins as f64,
            vs.iter().sum::<f64>() / bins as f64,
        );
        let sxy: f64 = ys.iter().zip(&vs).map(|(y, v)| (y - my) * (v - mv)).sum();
        let sxx: f64 = ys.iter().map(|y| (y - my) * (y - my)).sum();
        slopes.push(sxy / sxx);
        spins.push(spin / n as f64);
    }
    let slope = block_average(&slopes);
    let spin = block_average(&spins);
    eprintln!(
        "slope {} ± {} (γ̇ = {rate}); mean spin {} ± {} (-γ̇/2 = {})",
        slope.mean,
        slope.stderr,
        spin.mean,
        spin.stderr,
        -0.5 * rate
    );
    assert!(
        (slope.mean - rate).abs() < 4.0 * slope.stderr,
        "profile slope {} ± {} against γ̇ = {rate}",
        slope.mean,
        slope.stderr
    );
    assert!(
        slope.stderr < 0.05 * rate,
        "the slope is too noisy to test: ± {}",
        slope.stderr
    );
    assert!(
        (spin.mean + 0.5 * rate).abs() < 4.0 * spin.stderr,
        "mean spin {} ± {} against -γ̇/2 = {}",
        spin.mean,
        spin.stderr,
        -0.5 * rate
    );
    assert!(
        spin.stderr < 0.05 * rate,
        "the spin is too noisy to test: ± {}",
        spin.stderr
    );
    // The peculiar temperature stays near kT: the pair friction removes the viscous
    // heat η γ̇² per volume, but only through a small excess temperature. Balancing
    // the heating η γ̇²/ρ ≈ 0.06 per particle and time against the friction's
    // relaxation rate of the kinetic energy, γ ρ ∫ w_D d²r ≈ 4.7, gives an excess of
    // about 0.013 kT at this (large) shear rate; measured: 0.019 ± 0.004. So: the
    // mean over the samples, against its block error (a single sample fluctuates by
    // about 3 %), is not below kT and at most 0.03 kT above it.
    let t = block_average(&temps);
    eprintln!("temperature {} ± {}", t.mean, t.stderr);
    assert!(
        t.mean > 1.0 - 4.0 * t.stderr && t.mean < 1.03 && t.stderr < 0.01,
        "temperature {} ± {} against kT = 1 plus a viscous-heating excess below 0.03",
        t.mean,
        t.stderr
    );
}

fn sheared_run<D: Dim>(lengths: D::Vector, integrator: Integrator, threads: usize, steps: (u64, u64)) -> Vec<u64> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let model = fpm_model(D::D, 1.0, 3.0, 25.0, 4.5, Some(0.1));
        let b = SimBox::<D>::new(lengths, [true; 3]).sheared(0.8);
        let n = (b.volume() * 3.0).round() as usize;
        let p = random_particles(&model, &b, &[n], 83);
        let mut set = settings(0.02, 0.65, NoiseForm::Projected, 83);
        set.integrator = integrator;
        let mut sim = Simulation::new(model.clone(), b.clone(), p, set);
        sim.run(steps.0).unwrap();
        if steps.1 > 0 {
            let snap = sim.snapshot();
            drop(sim);
            sim = Simulation::from_snapshot(model, b, snap, set);
            sim.run(steps.1).unwrap();
        }
        let mut bits = state_bits(&sim.particles);
        bits.extend(sim.forces().iter().flat_map(|f| (0..D::D).map(move |k| f[k].to_bits())));
        bits.push(sim.sim_box.shear_offset.to_bits());
        bits
    })
}

#[test]
fn sheared_runs_resume_exactly_and_ignore_the_thread_count() {
    for integrator in [Integrator::DpdVelocityVerlet { lambda: 0.65 }, pair_split()] {
        let straight = sheared_run::<D3>(Vect([6.0, 8.0, 5.0]), integrator, 1, (120, 0));
        assert!(
            straight == sheared_run::<D3>(Vect([6.0, 8.0, 5.0]), integrator, 1, (70, 50)),
            "{integrator:?}: resumed 3D run differs"
        );
        assert!(
            straight == sheared_run::<D3>(Vect([6.0, 8.0, 5.0]), integrator, 2, (120, 0)),
            "{integrator:?}: 3D run on 2 threads differs"
        );
        let straight = sheared_run::<D2>(Vect([12.0, 10.0]), integrator, 1, (120, 0));
        assert!(straight == sheared_run::<D2>(Vect([12.0, 10.0]), integrator, 1, (33, 87)));
        assert!(straight == sheared_run::<D2>(Vect([12.0, 10.0]), integrator, 3, (120, 0)));
    }
}

/// Particles cross the sheared boundary many times during these runs (γ̇ L_y = 6.4
/// per unit time), and the box displacement wraps around L_x: the runs must stay
/// finite and keep the pair forces exactly antisymmetric (total pair force zero).
#[test]
fn pair_forces_sum_to_zero_across_the_sheared_boundary() {
    let model = fpm_model(3, 1.0, 3.0, 25.0, 4.5, Some(0.1));
    let b = SimBox::<D3>::new(Vect([6.0, 8.0, 5.0]), [true; 3]).sheared(0.8);
    let p = random_particles(&model, &b, &[720], 9);
    let mut sim = Simulation::new(model, b, p, settings(0.02, 0.5, NoiseForm::Projected, 9));
    for _ in 0..20 {
        sim.run(10).unwrap();
        let total = sim.forces().iter().fold(Vect([0.0; 3]), |a, &f| a + f);
        let scale: f64 = sim.forces().iter().map(|f| f.norm()).sum();
        assert!(total.norm() < 1e-12 * scale, "net pair force {total:?}");
    }
}
