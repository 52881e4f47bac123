//! Bonds and angles as a force term: the exact statics of a phantom chain,
//! conservation of momentum and angular momentum, the same bits on any thread count,
//! a FENE bond stretched too far named, and the virial of bonds and angles.

mod common;

use common::*;
use fpmd_core::forces::bonds::{Angle, AngleStyle, Bond, BondStyle, Bonds};
use fpmd_core::prelude::*;
use fpmd_core::stats::block_average;
use std::sync::Arc;

/// Linear chains of `length` beads of consecutive tags, `chains` of them, of style 0.
fn chain_bonds(chains: usize, length: usize) -> Vec<Bond> {
    (0..chains)
        .flat_map(|c| {
            (0..length - 1).map(move |k| {
                let t = (c * length + k) as u32;
                Bond {
                    tags: (t, t + 1),
                    style: 0,
                }
            })
        })
        .collect()
}

/// The angles at the inner beads of the chains of [`chain_bonds`], of style 0.
fn chain_angles(chains: usize, length: usize) -> Vec<Angle> {
    (0..chains)
        .flat_map(|c| {
            (1..length - 1).map(move |k| {
                let t = (c * length + k) as u32;
                Angle {
                    tags: (t - 1, t, t + 1),
                    style: 0,
                }
            })
        })
        .collect()
}

/// Chains laid out as random walks of steps `step` from random starts (tags in
/// chain order), at temperature `kt`: an equilibrium bond-length distribution for a
/// harmonic spring with `⟨b²⟩ = D step²/D`, roughly.
fn chain_particles<D: Dim>(
    model: &Model,
    sim_box: &SimBox<D>,
    chains: usize,
    length: usize,
    step: f64,
    seed: u64,
) -> Particles<D> {
    let mut p = random_particles(model, sim_box, &[chains * length], seed);
    let mut u = Uniforms::new(seed + 1);
    for c in 0..chains {
        for k in 1..length {
            let i = c * length + k;
            let dir: D::Vector = u.vector(1.0);
            let len = dir.dot(dir).sqrt().max(1e-9);
            p.positions[i] = p.positions[i - 1] + dir * (step / len);
        }
    }
    for x in &mut p.positions {
        let mut image = [0; 3];
        sim_box.wrap(x, &mut image);
    }
    p
}

/// The end-to-end and gyration radii squared of the chains, unwrapped by the
/// minimum image bond by bond.
fn chain_sizes<D: Dim>(p: &Particles<D>, sim_box: &SimBox<D>, chains: usize, length: usize) -> (f64, f64, f64) {
    let index = p.index_by_tag();
    let (mut b2, mut ree2, mut rg2) = (0.0, 0.0, 0.0);
    for c in 0..chains {
        let mut at = vec![D::Vector::zero(); length];
        for k in 1..length {
            let (i, j) = (index[c * length + k], index[c * length + k - 1]);
            let d = sim_box.minimum_image(p.positions[i] - p.positions[j]);
            b2 += d.dot(d);
            at[k] = at[k - 1] + d;
        }
        let end = at[length - 1];
        ree2 += end.dot(end);
        let mean = at.iter().fold(D::Vector::zero(), |s, &x| s + x) * (1.0 / length as f64);
        rg2 += at.iter().map(|&x| (x - mean).dot(x - mean)).sum::<f64>() / length as f64;
    }
    (
        b2 / (chains * (length - 1)) as f64,
        ree2 / chains as f64,
        rg2 / chains as f64,
    )
}

/// Beads of mass 1 at density 3 with no conservative force between them, DPD's
/// friction and noise on every pair: a phantom chain's solvent and its own beads.
fn phantom_model(dimension: usize, kt: f64) -> Model {
    Model::new(&model_spec(
        dimension,
        kt,
        3.0,
        one_type(1.0, None),
        Conservative::Dpd { a: 0.0 },
        friction(4.5, 0.0),
    ))
    .unwrap()
}

/// A phantom chain (no conservative force between any beads, harmonic springs of
/// rest length 0) is Gaussian: `⟨b²⟩ = D kT/k`, `⟨R_ee²⟩ = (N - 1)⟨b²⟩` and
/// `⟨R_g²⟩ = ⟨b²⟩ (N² - 1)/(6N)`, each within 4 standard errors (block averages of
/// samples every 0.5 time units), with the friction and noise of DPD on every pair.
fn check_phantom_chain<D: Dim>(integrator: Integrator, dt: f64, seed: u64) {
    // Samples every 0.5 time units after 10 of equilibration (about one Rouse time).
    let (kt, k, length) = (1.0, 3.0, 10);
    let model = phantom_model(D::D, kt);
    let edge = if D::D == 3 { 6.0 } else { 16.0 };
    let sim_box = SimBox::<D>::new(D::vector_from_xyz([edge; 3]), [true; 3]);
    let n = (3.0 * sim_box.volume()) as usize / length * length;
    let chains = n / length;
    let b2_exact = D::D as f64 * kt / k;
    let p = chain_particles(&model, &sim_box, chains, length, b2_exact.sqrt(), seed);
    let bonds = Bonds::new(vec![BondStyle::Harmonic { k, r0: 0.0 }], chain_bonds(chains, length), n).unwrap();
    let settings = Settings {
        integrator,
        ..settings(dt, 0.5, NoiseForm::Projected, seed)
    };
    let mut sim = Simulation::new(model, sim_box.clone(), p, settings);
    sim.add_force_term(Arc::new(bonds));
    let every = (0.5 / dt).round() as u64;
    sim.run(20 * every).unwrap();
    let (mut b2, mut ree2, mut rg2) = (vec![], vec![], vec![]);
    let mut temperature = vec![];
    for _ in 0..300 {
        sim.run(every).unwrap();
        let (b, e, g) = chain_sizes(&sim.particles, &sim_box, chains, length);
        b2.push(b);
        ree2.push(e);
        rg2.push(g);
        temperature.push(sim.thermo().temperature);
    }
    let nn = length as f64;
    let kt_kinetic = block_average(&temperature);
    let want = [
        ("<b²>", b2_exact, block_average(&b2)),
        ("<R_ee²>", (nn - 1.0) * b2_exact, block_average(&ree2)),
        ("<R_g²>", b2_exact * (nn * nn - 1.0) / (6.0 * nn), block_average(&rg2)),
    ];
    for (what, exact, got) in want {
        eprintln!(
            "D={} {integrator:?} dt {dt}: {what} = {:.4} ± {:.4}, exact {exact:.4} (kinetic kT {:.4} ± {:.4})",
            D::D,
            got.mean,
            got.stderr,
            kt_kinetic.mean,
            kt_kinetic.stderr
        );
        assert!(
            (got.mean - exact).abs() < 4.0 * got.stderr,
            "D={} {integrator:?}: {what} = {} ± {}, exact {exact}",
            D::D,
            got.mean,
            got.stderr
        );
        assert!(
            got.stderr < 0.02 * exact,
            "{what}: the error {} is too large to test",
            got.stderr
        );
    }
}

/// Velocity Verlet's own error in the temperature is of order γ dt (docs/integrators.md):
/// +0.8 % in ⟨b²⟩ at dt = 0.01, so it is tested at dt = 0.0025 (3D only, for time).
#[test]
#[ignore = "long statistical tier: cargo test --workspace --release -- --include-ignored (as CI does)"]
fn a_phantom_chain_is_gaussian_with_velocity_verlet() {
    check_phantom_chain::<D3>(Integrator::DpdVelocityVerlet { lambda: 0.5 }, 0.0025, 3);
}

#[test]
#[ignore = "long statistical tier: cargo test --workspace --release -- --include-ignored (as CI does)"]
fn a_phantom_chain_is_gaussian_with_pair_split() {
    let split = Integrator::PairSplit {
        order: SplitOrder::Symmetric,
        substeps: 1,
    };
    check_phantom_chain::<D3>(split, 0.01, 5);
    check_phantom_chain::<D2>(split, 0.01, 6);
}

/// In an open box, a droplet of FPM particles with spin whose particles are chained
/// by harmonic and FENE bonds, with angles of both styles, keeps its total linear and
/// angular momentum to round-off, and the bonds' energy is in the thermo.
#[test]
fn bonds_conserve_momentum_and_angular_momentum() {
    let (kt, inertia, density) = (0.3, 0.1, 5.0);
    let model = Model::new(&model_spec(
        3,
        kt,
        density,
        one_type(1.0, Some(inertia)),
        cohesive_conservative(3, 20.0, density),
        friction(4.5, 4.5),
    ))
    .unwrap();
    let p = lattice::<D3>(4, 0.55, [2.0, -3.0, 1.5], kt, inertia, 3);
    let n = p.len();
    let b = SimBox::<D3>::new(Vect([4.0; 3]), [false; 3]);
    let mut sim = Simulation::new(model, b, p, settings(0.01, 0.5, NoiseForm::Projected, 29));
    let without = sim.virial().unwrap().potential_energy;
    let styles = vec![
        BondStyle::Harmonic { k: 50.0, r0: 0.55 },
        // Long enough for the bonds from the end of a lattice row to the next.
        BondStyle::Fene {
            k: 30.0,
            r_max: 3.0,
            wca: Some((1.0, 0.5)),
        },
    ];
    let bonds: Vec<Bond> = (0..n as u32 - 1)
        .map(|t| Bond {
            tags: (t, t + 1),
            style: t as usize % 2,
        })
        .collect();
    // Angles of both styles at every inner bead, far from their rest angles on the
    // lattice (straight rows are 180°, the turns 90° or less).
    let angle_styles = vec![
        AngleStyle::Harmonic {
            k: 8.0,
            theta0: 100f64.to_radians(),
        },
        AngleStyle::Cosine {
            k: 12.0,
            theta0: 150f64.to_radians(),
        },
    ];
    let angles: Vec<Angle> = (1..n as u32 - 1)
        .map(|t| Angle {
            tags: (t - 1, t, t + 1),
            style: t as usize % 2,
        })
        .collect();
    let term = Arc::new(
        Bonds::new(styles, bonds, n)
            .unwrap()
            .with_angles(angle_styles, angles, n)
            .unwrap(),
    );
    term.check_lengths(&sim.particles, &sim.sim_box).unwrap();
    sim.set_bonds(term.clone());
    assert!(sim.virial().unwrap().potential_energy > without);
    let t0 = sim.thermo();
    let scale = angular_momentum_scale(&sim.particles, inertia);
    for _ in 0..10 {
        sim.run(50).unwrap();
        let t = sim.thermo();
        assert!(
            diff3(t.momentum, t0.momentum) < 1e-12 * n as f64,
            "momentum {:?}",
            t.momentum
        );
        let err = diff3(t.angular_momentum, t0.angular_momentum) / scale;
        assert!(err < 1e-10, "step {}: |ΔJ|/scale = {err:e}", sim.step);
    }
    assert_eq!(term.overstretched(), None);
}

/// The same run on 1 and 2 threads, with chains (bonds and angles) that cross the
/// cell and periodic boundaries, gives the same bits.
#[test]
fn bonds_give_the_same_bits_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let model = fpm_model(3, 1.0, 3.0, 25.0, 4.5, Some(0.1));
            let sim_box = SimBox::<D3>::new(Vect([6.0; 3]), [true; 3]);
            let (chains, length) = (32, 20);
            let n = 648;
            let mut p = chain_particles(&model, &sim_box, chains, length, 0.7, 8);
            // The solvent: the particles after the chains, where random_particles put them.
            let solvent = random_particles(&model, &sim_box, &[n], 8);
            for i in chains * length..n {
                p.positions.push(solvent.positions[i]);
                p.velocities.push(solvent.velocities[i]);
                p.spins.push(solvent.spins[i]);
                p.types.push(0);
                p.tags.push(i as u32);
                p.images.push([0; 3]);
            }
            let styles = vec![BondStyle::Fene {
                k: 30.0,
                r_max: 2.0,
                wca: None,
            }];
            let bonds = Bonds::new(styles, chain_bonds(chains, length), n)
                .unwrap()
                .with_angles(
                    vec![AngleStyle::Harmonic { k: 6.0, theta0: 2.0 }],
                    chain_angles(chains, length),
                    n,
                )
                .unwrap();
            bonds.check_lengths(&p, &sim_box).unwrap();
            let mut sim = Simulation::new(model, sim_box, p, settings(0.01, 0.65, NoiseForm::Projected, 8));
            sim.set_bonds(Arc::new(bonds));
            sim.run(200).unwrap();
            (sim.snapshot(), sim.thermo())
        })
    };
    let (one, t1) = run(1);
    let (two, t2) = run(2);
    assert_same_state(&one.particles, &two.particles, "1 and 2 threads");
    assert_eq!(t1, t2);
}

/// A FENE bond pulled past its largest extension stops the run, and the term names
/// the bond and the step.
#[test]
fn an_overstretched_fene_bond_is_named() {
    let model = fpm_model(3, 1.0, 3.0, 25.0, 4.5, None);
    let sim_box = SimBox::<D3>::new(Vect([5.0; 3]), [true; 3]);
    let mut p = random_particles(&model, &sim_box, &[375], 2);
    p.positions[7] = Vect([1.0, 1.0, 1.0]);
    p.positions[8] = Vect([2.2, 1.0, 1.0]);
    // Apart at a speed the FENE spring cannot stop within a step.
    p.velocities[7] = Vect([-40.0, 0.0, 0.0]);
    p.velocities[8] = Vect([40.0, 0.0, 0.0]);
    let styles = vec![BondStyle::Fene {
        k: 30.0,
        r_max: 1.5,
        wca: None,
    }];
    let bonds = Arc::new(Bonds::new(styles, vec![Bond { tags: (7, 8), style: 0 }], 375).unwrap());
    bonds.check_lengths(&p, &sim_box).unwrap();
    let mut sim = Simulation::new(
        model,
        sim_box.clone(),
        p.clone(),
        settings(0.01, 0.5, NoiseForm::Projected, 2),
    );
    sim.add_force_term(bonds.clone());
    let err = sim.run(20).unwrap_err();
    assert!(matches!(err, RunError::NonFinite { .. }), "{err}");
    let o = bonds.overstretched().expect("the bond is named");
    assert_eq!(o.bond.tags, (7, 8));
    assert!(o.length >= 1.5);
    assert!(o
        .to_string()
        .starts_with(&format!("at step {} the bond between particles 7 and 8 is", o.step)));
    // And a state that starts overstretched is refused before the run.
    let mut q = p;
    q.positions[8] = Vect([2.6, 1.0, 1.0]);
    let e = bonds.check_lengths(&q, &sim_box).unwrap_err();
    assert_eq!(
        e,
        "the bond between particles 7 and 8 is 1.6000 long at the start, past its largest extension 1.5 (a FENE bond)"
    );
}

/// The bonds' virial is in the pressure: at kT = 0, with no pair force (a = 0) and
/// the particles at rest, `P = (1/(D V)) Σ r_ij · F_ij = −(k/(D V)) Σ r²` for springs of
/// rest length 0, and the tensor is `−(k/V) Σ r ⊗ r`; the energy is `(k/2) Σ r²` per
/// particle of the thermo.
#[test]
fn the_bonds_virial_is_in_the_pressure_tensor() {
    for k in [1.0, 7.5] {
        let model = phantom_model(3, 0.0);
        let sim_box = SimBox::<D3>::new(Vect([5.0; 3]), [true; 3]);
        let (chains, length) = (10, 6);
        let p = chain_particles(&model, &sim_box, chains, length, 0.8, 4);
        let n = p.len();
        let bonds = chain_bonds(chains, length);
        let (mut sum_rr, mut sum_r2) = ([[0.0; 3]; 3], 0.0);
        let index = p.index_by_tag();
        for b in &bonds {
            let (i, j) = (index[b.tags.0 as usize], index[b.tags.1 as usize]);
            let d = sim_box.minimum_image(p.positions[i] - p.positions[j]);
            sum_r2 += d.dot(d);
            for a in 0..3 {
                for c in 0..3 {
                    sum_rr[a][c] += d[a] * d[c];
                }
            }
        }
        let term = Bonds::new(vec![BondStyle::Harmonic { k, r0: 0.0 }], bonds, n).unwrap();
        let mut sim = Simulation::new(model, sim_box.clone(), p, settings(0.01, 0.5, NoiseForm::Projected, 4));
        sim.add_force_term(Arc::new(term));
        let t = sim.thermo();
        let v = sim_box.volume();
        let want = -k * sum_r2 / (3.0 * v);
        assert!(
            (t.pressure - want).abs() < 1e-12 * want.abs(),
            "{} against {want}",
            t.pressure
        );
        for a in 0..3 {
            for c in 0..3 {
                let w = -k * sum_rr[a][c] / v;
                assert!((t.pressure_tensor[a][c] - w).abs() < 1e-12 * want.abs(), "P_{a}{c}");
            }
        }
        let energy = 0.5 * k * sum_r2 / n as f64;
        assert!(
            (t.potential_energy - energy).abs() < 1e-12 * energy,
            "{}",
            t.potential_energy
        );
    }
}

/// The angles' virial is in the pressure tensor: at kT = 0 with no pair force and the
/// particles at rest, the tensor is `(1/V) Σ (a ⊗ F_i + b ⊗ F_k)` over the angles
/// (a term of angles alone, no bonds), and the energy is the angles' sum.
#[test]
fn the_angles_virial_is_in_the_pressure_tensor() {
    let model = phantom_model(3, 0.0);
    let sim_box = SimBox::<D3>::new(Vect([5.0; 3]), [true; 3]);
    let (chains, length) = (10, 6);
    let p = chain_particles(&model, &sim_box, chains, length, 0.8, 5);
    let n = p.len();
    let style = AngleStyle::Cosine { k: 7.0, theta0: 1.9 };
    let angles = chain_angles(chains, length);
    let index = p.index_by_tag();
    let (mut want, mut energy) = ([[0.0; 3]; 3], 0.0);
    for an in &angles {
        let (i, j, k) = (
            index[an.tags.0 as usize],
            index[an.tags.1 as usize],
            index[an.tags.2 as usize],
        );
        let a = sim_box.minimum_image(p.positions[i] - p.positions[j]);
        let b = sim_box.minimum_image(p.positions[k] - p.positions[j]);
        let (v, fi, fk) = fpmd_core::forces::bonds::angle_forces(&style, a, b);
        energy += v;
        for x in 0..3 {
            for y in 0..3 {
                want[x][y] += (a[x] * fi[y] + b[x] * fk[y]) / sim_box.volume();
            }
        }
    }
    let term = Bonds::new(vec![], vec![], n)
        .unwrap()
        .with_angles(vec![style], angles, n)
        .unwrap();
    let mut sim = Simulation::new(model, sim_box, p, settings(0.01, 0.5, NoiseForm::Projected, 5));
    sim.set_bonds(Arc::new(term));
    let t = sim.thermo();
    let scale = want.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    assert!(scale > 0.0);
    for x in 0..3 {
        for y in 0..3 {
            assert!(
                (t.pressure_tensor[x][y] - want[x][y]).abs() < 1e-12 * scale,
                "P_{x}{y}: {} against {}",
                t.pressure_tensor[x][y],
                want[x][y]
            );
        }
    }
    // Symmetric: the angles exert no net torque.
    assert!((t.pressure_tensor[0][1] - t.pressure_tensor[1][0]).abs() < 1e-12 * scale);
    let per = energy / n as f64;
    assert!((t.potential_energy - per).abs() < 1e-12 * per, "{}", t.potential_energy);
}

/// With bonds and angles, each particle's share of the virial (the pair loop's and the
/// bonds') sums to the whole virial, so that a stress profile holds the bonded stress:
/// a bond's half to each of its particles, an angle's third to each of its three.
#[test]
fn the_particle_stresses_hold_the_bonded_virial() {
    let model = fpm_model(3, 1.0, 3.0, 25.0, 4.5, None);
    let sim_box = SimBox::<D3>::new(Vect([5.0; 3]), [true; 3]);
    let (chains, length) = (12, 8);
    let p = chain_particles(&model, &sim_box, chains, length, 0.8, 6);
    let n = p.len();
    let term = Bonds::new(
        vec![BondStyle::Harmonic { k: 4.0, r0: 0.0 }],
        chain_bonds(chains, length),
        n,
    )
    .unwrap()
    .with_angles(
        vec![AngleStyle::Harmonic { k: 3.0, theta0: 2.0 }],
        chain_angles(chains, length),
        n,
    )
    .unwrap();
    let mut sim = Simulation::new(model, sim_box, p, settings(0.01, 0.5, NoiseForm::Projected, 6));
    sim.set_bonds(Arc::new(term));
    sim.request_particle_stress(true);
    for step in 0..6 {
        sim.step(true).unwrap();
        assert_stresses_sum_to_the_virial(&sim, &format!("step {step}"));
    }
}

/// The angle between the two bonds of phantom trimers (no pair force, stiff harmonic
/// springs of rest length 1, an angle term at the middle bead) follows Boltzmann's
/// law, `p(θ) ∝ sin θ e^{−V(θ)/kT}` in 3D and `p(θ) ∝ e^{−V(θ)/kT}` in 2D (a central
/// bond potential leaves the angle independent of the bond lengths): ⟨cos θ⟩ within 4
/// standard errors of the exact integral, for both angle styles. (Springs of rest
/// length 0 let a bond shrink to nothing, where the angle's force, ∝ 1/b, diverges.)
fn check_angle_distribution<D: Dim>(style: AngleStyle, seed: u64) {
    let (kt, k, r0, length) = (1.0, 20.0, 1.0, 3);
    let model = phantom_model(D::D, kt);
    let edge = if D::D == 3 { 5.0 } else { 12.0 };
    let sim_box = SimBox::<D>::new(D::vector_from_xyz([edge; 3]), [true; 3]);
    let n = (3.0 * sim_box.volume()) as usize / length * length;
    let chains = n / length;
    let p = chain_particles(&model, &sim_box, chains, length, r0, seed);
    let term = Bonds::new(vec![BondStyle::Harmonic { k, r0 }], chain_bonds(chains, length), n)
        .unwrap()
        .with_angles(vec![style], chain_angles(chains, length), n)
        .unwrap();
    let dt = 0.01;
    let settings = Settings {
        integrator: Integrator::PairSplit {
            order: SplitOrder::Symmetric,
            substeps: 1,
        },
        ..settings(dt, 0.5, NoiseForm::Projected, seed)
    };
    let mut sim = Simulation::new(model, sim_box.clone(), p, settings);
    sim.set_bonds(Arc::new(term));
    let every = (0.5 / dt).round() as u64;
    sim.run(10 * every).unwrap();
    let mut cosines = vec![];
    for _ in 0..150 {
        sim.run(every).unwrap();
        let p = &sim.particles;
        let index = p.index_by_tag();
        let mut sum = 0.0;
        for c in 0..chains {
            let at = |k: usize| p.positions[index[c * length + k]];
            let a = sim_box.minimum_image(at(0) - at(1));
            let b = sim_box.minimum_image(at(2) - at(1));
            sum += a.dot(b) / (a.dot(a) * b.dot(b)).sqrt();
        }
        cosines.push(sum / chains as f64);
    }
    // The exact mean, by Simpson's rule over θ in [0, π].
    let weight = |t: f64| {
        let (v, _) = style.energy_derivative(t, t.cos(), t.sin());
        let measure = if D::D == 3 { t.sin() } else { 1.0 };
        measure * (-v / kt).exp()
    };
    let m = 20_000;
    let h = std::f64::consts::PI / m as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..=m {
        let t = i as f64 * h;
        let w = if i == 0 || i == m {
            1.0
        } else if i % 2 == 1 {
            4.0
        } else {
            2.0
        };
        num += w * weight(t) * t.cos();
        den += w * weight(t);
    }
    let exact = num / den;
    let got = block_average(&cosines);
    eprintln!(
        "D={} {style:?}: <cos θ> = {:.4} ± {:.4}, exact {exact:.4}",
        D::D,
        got.mean,
        got.stderr
    );
    assert!(
        got.stderr > 0.0 && got.stderr < 0.01,
        "the error {} cannot test",
        got.stderr
    );
    assert!(
        (got.mean - exact).abs() < 4.0 * got.stderr,
        "D={} {style:?}: <cos θ> = {} ± {}, exact {exact}",
        D::D,
        got.mean,
        got.stderr
    );
}

#[test]
#[ignore = "long statistical tier: cargo test --workspace --release -- --include-ignored (as CI does)"]
fn the_angle_between_bonds_follows_boltzmann() {
    check_angle_distribution::<D3>(AngleStyle::Harmonic { k: 3.0, theta0: 2.0 }, 7);
    check_angle_distribution::<D3>(AngleStyle::Cosine { k: 6.0, theta0: 1.2 }, 8);
    check_angle_distribution::<D2>(AngleStyle::Harmonic { k: 3.0, theta0: 2.0 }, 9);
}
