//! Exact invariants (docs/model.md §3, §7): antisymmetric pair forces, conservation of
//! linear momentum (periodic box) and of total angular momentum (open box), no
//! friction in rigid rotation, and bitwise reproducibility across thread counts and
//! across a snapshot and resume.

mod common;

use common::*;
use fpmd_core::math::{Vect, D2, D3};
use fpmd_core::model::{pair_force, pair_torque, PairModel};
use fpmd_core::prelude::*;

/// A non-central model whose literal noise uses all three parts Ã, B̃, C̃.
fn full_noise_model(dimension: usize) -> PairModel {
    let amp = |amplitude: f64, s: f64| Amplitude {
        amplitude,
        weight: Weight::Power { s },
    };
    pair_model(
        dimension,
        1.0,
        Conservative::Dpd { a: 25.0 },
        Dissipation::NoiseAmplitudes {
            sigma: 3.0,
            a_tilde: amp(0.8, 1.0),
            b_tilde: amp(1.1, 0.5),
            c_tilde: amp(0.6, 1.5),
        },
    )
}

fn bits<V: VectorOps>(v: V) -> Vec<u64> {
    (0..V::LEN).map(|k| v[k].to_bits()).collect()
}

/// `pair_force(j, i)` is bitwise `-pair_force(i, j)`, each term, noise included, and
/// the two torques are bitwise equal.
fn check_antisymmetry<D: Dim>(pm: &PairModel, form: NoiseForm) {
    let mut rnd = Uniforms::new(21 + D::D as u64);
    let mut nonzero_noise = 0;
    let mut tested = 0;
    for k in 0..2000u64 {
        let rij: D::Vector = rnd.vector(0.6);
        let r2 = rij.dot(rij);
        if r2 >= 1.0 || r2 == 0.0 {
            continue;
        }
        let (vi, vj): (D::Vector, D::Vector) = (rnd.vector(2.0), rnd.vector(2.0));
        let (wi, wj): (D::Spin, D::Spin) = (rnd.vector(3.0), rnd.vector(3.0));
        let (ti, tj) = ((k % 13) as u32, (k % 13 + 1 + k % 5) as u32);
        let noise = noise_source(5, k, (2.0f64 / 0.01).sqrt(), form);
        let mji = -rij;
        let a = pair_force::<D>(pm, rij, r2, vi - vj, wi + wj, &noise, ti, tj);
        let b = pair_force::<D>(pm, mji, mji.dot(mji), vj - vi, wj + wi, &noise, tj, ti);
        assert_eq!(bits(a.conservative), bits(-b.conservative), "F^C, {form:?} D={}", D::D);
        assert_eq!(bits(a.dissipative), bits(-b.dissipative), "F^D, {form:?} D={}", D::D);
        assert_eq!(bits(a.random), bits(-b.random), "F~, {form:?} D={}", D::D);
        assert_eq!(bits(a.total()), bits(-b.total()), "F, {form:?} D={}", D::D);
        let (na, nb) = (pair_torque::<D>(rij, a.total()), pair_torque::<D>(mji, b.total()));
        assert_eq!(bits(na), bits(nb), "N, {form:?} D={}", D::D);
        if a.random.dot(a.random) > 0.0 {
            nonzero_noise += 1;
        }
        tested += 1;
    }
    assert!(
        tested > 1000 && nonzero_noise == tested,
        "{tested} pairs, {nonzero_noise} with noise"
    );
}

#[test]
fn pair_forces_are_bitwise_antisymmetric() {
    // Non-central (all of Ã, B̃, C̃) and central (standard DPD, T_perp = 0).
    let dpd = |d| pair_model(d, 1.0, Conservative::Dpd { a: 25.0 }, friction(4.5, 0.0));
    for form in [NoiseForm::Projected, NoiseForm::Matrix] {
        check_antisymmetry::<D3>(&full_noise_model(3), form);
        check_antisymmetry::<D2>(&full_noise_model(2), form);
        check_antisymmetry::<D3>(&dpd(3), form);
        check_antisymmetry::<D2>(&dpd(2), form);
    }
}

/// Runs `steps` steps and checks `|P| < 1e-12 sqrt(N m kT)` every 100 steps.
fn check_momentum<D: Dim>(lengths: D::Vector, density: f64, form: NoiseForm) {
    let kt = 1.0;
    let model = fpm_model(D::D, kt, density, 25.0, 4.5, Some(0.1));
    let b = SimBox::<D>::new(lengths, [true; 3]);
    let n = (b.volume() * density).round() as usize;
    let p = random_particles(&model, &b, &[n], 17);
    let mut sim = Simulation::new(model, b, p, settings(0.01, 0.65, form, 17));
    let scale = (n as f64 * kt).sqrt();
    let p0 = sim.thermo().momentum;
    assert!(diff3(p0, [0.0; 3]) < 1e-13 * scale, "initial momentum {p0:?}");
    let v0 = sim.particles.velocities.clone();
    for block in 0..10 {
        sim.run(100).unwrap();
        let p = sim.thermo().momentum;
        let err = diff3(p, p0) / scale;
        assert!(
            err < 1e-12,
            "D={} {form:?}: after {} steps |ΔP|/sqrt(N m kT) = {err:e}",
            D::D,
            100 * (block + 1)
        );
    }
    // The dynamics did something: the velocities decorrelated from the start.
    let idx = sim.particles.index_by_tag();
    let moved: f64 = (0..n)
        .map(|t| {
            let d = sim.particles.velocities[idx[t]] - v0[t];
            d.dot(d)
        })
        .sum();
    assert!(moved > 0.5 * n as f64 * D::D as f64 * kt);
}

#[test]
fn momentum_is_conserved_with_noise_in_a_periodic_box() {
    check_momentum::<D3>(Vect([5.0, 5.0, 5.0]), 3.0, NoiseForm::Projected);
    check_momentum::<D2>(Vect([10.0, 10.0]), 4.0, NoiseForm::Matrix);
}

/// The largest distance of a particle from the centre of mass.
fn droplet_radius<D: Dim>(p: &Particles<D>) -> f64 {
    let mut cm = D::Vector::zero();
    for x in &p.positions {
        cm += *x;
    }
    let cm = cm * (1.0 / p.len() as f64);
    p.positions
        .iter()
        .map(|x| (*x - cm).dot(*x - cm).sqrt())
        .fold(0.0, f64::max)
}

/// A self-bound droplet in an open box: a soft core with an attractive well (see
/// [`Cohesive`]), γ_par = γ_perp = 4.5, I = 0.1, noise on. Total angular momentum
/// (orbital + spin) must stay fixed to round-off over 1000 steps while the spin part
/// alone changes by a lot, and the droplet must stay together (the pairs interact
/// throughout).
fn check_angular_momentum<D: Dim>(per_side: usize, form: NoiseForm) {
    let (kt, inertia, density) = (0.3, 0.1, 5.0);
    let spec = model_spec(
        D::D,
        kt,
        density,
        one_type(1.0, Some(inertia)),
        cohesive_conservative(D::D, 20.0, density),
        friction(4.5, 4.5),
    );
    let model = Model::new(&spec).unwrap();
    // Away from the origin so that the orbital part is large.
    let p = lattice::<D>(per_side, 0.55, [2.0, -3.0, 1.5], kt, inertia, 3);
    let n = p.len();
    let b = SimBox::<D>::new(D::vector_from_xyz([4.0; 3]), [false; 3]);
    let mut sim = Simulation::new(model, b, p, settings(0.01, 0.5, form, 29));
    let j0 = sim.thermo().angular_momentum;
    let s0 = spin_momentum(&sim.particles, inertia);
    let scale = angular_momentum_scale(&sim.particles, inertia);
    let mut max_spin_change: f64 = 0.0;
    let mut max_err: f64 = 0.0;
    let radius0 = droplet_radius(&sim.particles);
    for _ in 0..20 {
        sim.run(50).unwrap();
        let j = sim.thermo().angular_momentum;
        let err = diff3(j, j0) / scale;
        assert!(
            err < 1e-10,
            "D={} {form:?} step {}: |ΔJ|/scale = {err:e}",
            D::D,
            sim.step
        );
        max_spin_change = max_spin_change.max(diff3(spin_momentum(&sim.particles, inertia), s0) / scale);
        max_err = max_err.max(err);
        // Still a droplet: no particle went further than 1 beyond the initial extent.
        let radius = droplet_radius(&sim.particles);
        assert!(
            radius < radius0 + 1.0,
            "D={}: the droplet fell apart ({radius} vs {radius0})",
            D::D
        );
    }
    eprintln!(
        "D={} {form:?}: N = {n}, max |ΔJ|/scale = {max_err:.1e}, spin part changed by {max_spin_change:.2e} of the scale (scale {scale:.1}), radius {radius0:.2} -> {:.2}",
        D::D,
        droplet_radius(&sim.particles)
    );
    // Spin and orbital angular momentum were exchanged: the test is not vacuous.
    assert!(
        max_spin_change > 1e-3,
        "spin part changed by only {max_spin_change:e} of the scale"
    );
}

#[test]
fn angular_momentum_is_conserved_in_an_open_box_3d() {
    check_angular_momentum::<D3>(4, NoiseForm::Projected);
    check_angular_momentum::<D3>(4, NoiseForm::Matrix);
}

#[test]
fn angular_momentum_is_conserved_in_an_open_box_2d() {
    check_angular_momentum::<D2>(7, NoiseForm::Projected);
    check_angular_momentum::<D2>(7, NoiseForm::Matrix);
}

/// A cluster in rigid motion, `v_i = V + Ω × r_i`, `ω_i = Ω`, has `u_ij = 0` for every
/// pair: no friction at all (kT = 0, no conservative force). The same cluster with
/// spins at rest feels a large friction (the control).
fn rigid_forces<D: Dim>(omega: D::Spin, v0: D::Vector, spinning: bool) -> (f64, f64) {
    let spec = model_spec(
        D::D,
        0.0,
        3.0,
        one_type(1.0, Some(0.1)),
        Conservative::None,
        friction(4.5, 3.0),
    );
    let model = Model::new(&spec).unwrap();
    let n = 40;
    let mut p = Particles::<D>::new(n);
    let mut rnd = Uniforms::new(31);
    for i in 0..n {
        let mut x = D::Vector::zero();
        for k in 0..D::D {
            x[k] = 1.5 + 0.8 * rnd.next();
        }
        p.positions[i] = x;
        p.velocities[i] = v0 + D::cross_vs(x, omega) * -1.0; // Ω × r = -(r × Ω)
        p.spins[i] = if spinning { omega } else { D::Spin::zero() };
    }
    let b = SimBox::<D>::new(D::vector_from_xyz([3.0; 3]), [false; 3]);
    let sim = Simulation::new(model, b, p, settings(0.01, 0.5, NoiseForm::Projected, 1));
    let fmax = sim.forces().iter().map(|f| f.dot(*f).sqrt()).fold(0.0, f64::max);
    let tmax = sim.torques().iter().map(|t| t.dot(*t).sqrt()).fold(0.0, f64::max);
    (fmax, tmax)
}

#[test]
fn rigid_rotation_feels_no_friction() {
    let (w3, v3) = (Vect([0.3, -0.5, 0.8]), Vect([0.2, 0.1, -0.4]));
    let (f_ctl, t_ctl) = rigid_forces::<D3>(w3, v3, false);
    let (f, t) = rigid_forces::<D3>(w3, v3, true);
    assert!(f_ctl > 1.0 && t_ctl > 0.1, "control: {f_ctl} {t_ctl}");
    assert!(
        f < 1e-12 * f_ctl && t < 1e-12 * t_ctl,
        "3D: |F| {f:e}, |N| {t:e} (control {f_ctl}, {t_ctl})"
    );

    let (w2, v2) = (Vect([0.9]), Vect([0.2, -0.3]));
    let (f_ctl, t_ctl) = rigid_forces::<D2>(w2, v2, false);
    let (f, t) = rigid_forces::<D2>(w2, v2, true);
    assert!(f_ctl > 1.0 && t_ctl > 0.1, "control: {f_ctl} {t_ctl}");
    assert!(
        f < 1e-12 * f_ctl && t < 1e-12 * t_ctl,
        "2D: |F| {f:e}, |N| {t:e} (control {f_ctl}, {t_ctl})"
    );
}

/// Everything a run produces, as bits in tag order: the state, the last forces and
/// torques, and the observables (with the virial).
fn fingerprint<D: Dim>(sim: &Simulation<D>) -> (Vec<u64>, Vec<u64>, String) {
    let idx = sim.particles.index_by_tag();
    let mut ft = vec![];
    for &i in &idx {
        ft.extend(bits(sim.forces()[i]));
        ft.extend(bits(sim.torques()[i]));
    }
    (state_bits(&sim.particles), ft, format!("{:?}", sim.thermo()))
}

fn run_with_threads<D: Dim>(
    threads: usize,
    lengths: D::Vector,
    density: f64,
    steps: u64,
) -> (Vec<u64>, Vec<u64>, String) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let model = fpm_model(D::D, 1.0, density, 25.0, 4.5, Some(0.1));
        let b = SimBox::<D>::new(lengths, [true; 3]);
        let n = (b.volume() * density).round() as usize;
        let p = random_particles(&model, &b, &[n], 41);
        let mut sim = Simulation::new(model, b, p, settings(0.01, 0.65, NoiseForm::Matrix, 41));
        sim.run(steps).unwrap();
        assert!(sim.cell_sorts() > 2, "the particles were re-sorted during the run");
        fingerprint(&sim)
    })
}

#[test]
fn trajectories_do_not_depend_on_the_thread_count() {
    // More than two chunks of 512 particles, so that the threads share the work.
    let one = run_with_threads::<D3>(1, Vect([8.0, 8.0, 8.0]), 3.0, 60);
    for k in [2, 3] {
        assert!(
            one == run_with_threads::<D3>(k, Vect([8.0, 8.0, 8.0]), 3.0, 60),
            "3D: 1 vs {k} threads"
        );
    }
    let one = run_with_threads::<D2>(1, Vect([24.0, 24.0]), 4.0, 60);
    for k in [2, 3] {
        assert!(
            one == run_with_threads::<D2>(k, Vect([24.0, 24.0]), 4.0, 60),
            "2D: 1 vs {k} threads"
        );
    }
}

/// 2n steps straight equal n steps, a snapshot, a new `Simulation` built from it, and
/// n more steps, bit for bit.
fn check_resume<D: Dim>(lengths: D::Vector, density: f64, lambda: f64, form: NoiseForm) {
    let n_steps = 100;
    let model = fpm_model(D::D, 1.0, density, 25.0, 4.5, Some(0.1));
    let b = SimBox::<D>::new(lengths, [true; 3]);
    let n = (b.volume() * density).round() as usize;
    let p = random_particles(&model, &b, &[n], 53);
    let set = settings(0.01, lambda, form, 53);
    let mut straight = Simulation::new(model.clone(), b.clone(), p.clone(), set);
    straight.run(2 * n_steps).unwrap();

    let mut first = Simulation::new(model.clone(), b.clone(), p, set);
    first.run(n_steps).unwrap();
    let snap = first.snapshot();
    drop(first);
    let mut resumed = Simulation::from_snapshot(model, b, snap, set);
    assert_eq!(resumed.step, n_steps);
    resumed.run(n_steps).unwrap();
    let what = format!("D={} λ={lambda} {form:?}", D::D);
    assert_same_state(&straight.particles, &resumed.particles, &what);
    assert!(
        fingerprint(&straight) == fingerprint(&resumed),
        "{what}: forces or observables differ"
    );
}

#[test]
fn snapshot_and_resume_is_bit_identical() {
    for lambda in [0.5, 0.65] {
        check_resume::<D3>(Vect([5.0, 5.0, 5.0]), 3.0, lambda, NoiseForm::Projected);
        check_resume::<D2>(Vect([10.0, 10.0]), 4.0, lambda, NoiseForm::Matrix);
    }
}

/// The storage order is bookkeeping: particles are stored by cell and, inside a cell,
/// by tag, so the same particles given in another order are stored in the same order
/// after the first sort, and the trajectory is bitwise the same. With λ ≠ 0.5 this
/// catches predicted velocities left in the storage order of before a re-sort.
fn check_order_independence<D: Dim>(lengths: D::Vector, density: f64, lambda: f64) {
    let model = fpm_model(D::D, 1.0, density, 25.0, 4.5, Some(0.1));
    let b = SimBox::<D>::new(lengths, [true; 3]);
    let n = (b.volume() * density).round() as usize;
    let p = random_particles(&model, &b, &[n], 61);
    let run = |p: Particles<D>| {
        let mut sim = Simulation::new(
            model.clone(),
            b.clone(),
            p,
            settings(0.01, lambda, NoiseForm::Projected, 61),
        );
        sim.run(40).unwrap();
        sim
    };
    let mut reversed = p.clone();
    let order: Vec<u32> = (0..n as u32).rev().collect();
    reversed.permute(&order);
    assert_ne!(reversed.tags, p.tags);
    let (a, c) = (run(p), run(reversed));
    assert_eq!(a.particles.tags, c.particles.tags, "the storage order is canonical");
    assert_same_state(
        &a.particles,
        &c.particles,
        &format!("D={} λ={lambda}, reversed input", D::D),
    );
}

#[test]
fn trajectories_do_not_depend_on_the_storage_order() {
    for lambda in [0.5, 0.65] {
        check_order_independence::<D3>(Vect([5.0, 5.0, 5.0]), 3.0, lambda);
        check_order_independence::<D2>(Vect([10.0, 10.0]), 4.0, lambda);
    }
}

/// Each particle's share of the pair virial sums to the virial, for both
/// integrators, through re-sorts.
#[test]
fn particle_stresses_sum_to_the_virial() {
    for integrator in [
        Integrator::DpdVelocityVerlet { lambda: 0.65 },
        Integrator::PairSplit {
            order: SplitOrder::Symmetric,
            substeps: 1,
        },
    ] {
        let model = fpm_model(3, 1.0, 3.0, 25.0, 4.5, Some(0.1));
        let b = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]).sheared(0.3);
        let p = random_particles(&model, &b, &[648], 5);
        let mut set = settings(0.02, 0.5, NoiseForm::Projected, 5);
        set.integrator = integrator;
        let mut sim = Simulation::new(model, b, p, set);
        sim.request_particle_stress(true);
        for step in 0..30 {
            sim.step(step % 7 == 0).unwrap();
            if step % 7 != 0 {
                continue;
            }
            assert_stresses_sum_to_the_virial(&sim, &format!("{integrator:?} step {step}"));
        }
    }
}
