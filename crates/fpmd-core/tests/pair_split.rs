//! The pair-split integrator (docs/model.md §5): exact invariants, determinism, temperature.

use fpmd_core::prelude::*;
use fpmd_core::stats::block_average;

fn model(d: usize, kt: f64, gamma: f64, inertia: Option<f64>) -> Model {
    Model::new(&ModelSpec {
        dimension: d,
        kt,
        number_density: 3.0,
        types: vec![
            ParticleType {
                name: "a".into(),
                mass: 1.0,
                inertia,
            },
            ParticleType {
                name: "b".into(),
                mass: 2.5,
                inertia: inertia.map(|i| 3.0 * i),
            },
        ],
        pairs: [(0, 0), (0, 1), (1, 1)]
            .into_iter()
            .map(|types| PairSpec {
                types,
                cutoff: 1.0,
                conservative: Conservative::Dpd { a: 25.0 },
                dissipation: Dissipation::Friction {
                    gamma_par: gamma,
                    gamma_perp: gamma,
                    weight_par: Weight::Power { s: 2.0 },
                    weight_perp: Weight::Power { s: 2.0 },
                },
            })
            .collect(),
    })
    .unwrap()
}

fn settings(dt: f64, order: SplitOrder) -> Settings {
    Settings {
        timestep: dt,
        integrator: Integrator::PairSplit { order, substeps: 1 },
        noise_form: NoiseForm::Projected,
        seed: 17,
    }
}

fn sim3(l: f64, periodic: bool, n: [usize; 2], dt: f64, order: SplitOrder, gamma: f64) -> Simulation<D3> {
    let m = model(3, 1.0, gamma, Some(0.1));
    let b = SimBox::<D3>::new(Vect([l; 3]), [periodic; 3]);
    let p = random_particles(&m, &b, &n, 17);
    Simulation::new(m, b, p, settings(dt, order))
}

#[test]
fn momentum_and_angular_momentum_are_exact_in_an_open_box() {
    for order in [SplitOrder::Before, SplitOrder::Symmetric] {
        let mut sim = sim3(4.0, false, [150, 42], 0.02, order, 4.5);
        let t0 = sim.thermo();
        sim.run(1000).unwrap();
        let t1 = sim.thermo();
        // Scales: momentum sqrt(N m kT) ≈ 16, angular momentum ≈ that × the size.
        for a in 0..3 {
            assert!(
                (t1.momentum[a] - t0.momentum[a]).abs() < 1e-12 * 16.0,
                "{order:?} P: {t0:?} {t1:?}"
            );
            let dj = (t1.angular_momentum[a] - t0.angular_momentum[a]).abs();
            assert!(dj < 1e-11 * 64.0, "{order:?} J_{a} changed by {dj}");
        }
        // The cluster is hot and alive: the spins moved.
        assert!(t1.spin_temperature > 0.1);
    }
}

#[test]
fn angular_momentum_is_exact_in_2d_too() {
    let m = model(2, 1.0, 4.5, Some(0.05));
    let b = SimBox::<D2>::new(Vect([6.0, 6.0]), [false; 3]);
    let p = random_particles(&m, &b, &[80, 28], 3);
    let mut sim = Simulation::new(m, b, p, settings(0.02, SplitOrder::Symmetric));
    let j0 = sim.thermo().angular_momentum[2];
    sim.run(1000).unwrap();
    let j1 = sim.thermo().angular_momentum[2];
    assert!((j1 - j0).abs() < 1e-11 * 60.0, "{j0} → {j1}");
}

/// Positions, velocities and spins in tag order.
type Trajectory<D> = (Vec<<D as Dim>::Vector>, Vec<<D as Dim>::Vector>, Vec<<D as Dim>::Spin>);

fn tagged<D: Dim>(sim: &Simulation<D>) -> Trajectory<D> {
    let p = &sim.particles;
    let idx = p.index_by_tag();
    (
        idx.iter().map(|&i| p.positions[i]).collect(),
        idx.iter().map(|&i| p.velocities[i]).collect(),
        idx.iter().map(|&i| p.spins[i]).collect(),
    )
}

#[test]
fn threads_and_resume_give_bit_identical_trajectories() {
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut sim = sim3(6.0, true, [500, 148], 0.03, SplitOrder::Symmetric, 4.5);
                sim.run(150).unwrap();
                tagged(&sim)
            })
    };
    let one = run(1);
    assert!(one == run(2), "1 and 2 threads differ");
    assert!(one == run(3), "1 and 3 threads differ");
    // Stop at 70, continue from the snapshot.
    let mut a = sim3(6.0, true, [500, 148], 0.03, SplitOrder::Symmetric, 4.5);
    a.run(70).unwrap();
    let snap = a.snapshot();
    let mut b = Simulation::from_snapshot(a.model.clone(), a.sim_box.clone(), snap, a.settings);
    b.run(80).unwrap();
    assert!(one == tagged(&b), "resume differs");
}

#[test]
fn temperatures_equal_kt_at_a_small_timestep() {
    // 648 particles at dt = 0.01: pair-split's temperature bias there is far below
    // the statistical error (it is 0.3 % at dt = 0.04, docs/integrators.md).
    let mut sim = sim3(6.0, true, [500, 148], 0.01, SplitOrder::Symmetric, 4.5);
    sim.run(300).unwrap();
    let (mut t, mut tw) = (vec![], vec![]);
    for _ in 0..1500 {
        sim.run(4).unwrap();
        let th = sim.thermo();
        t.push(th.temperature);
        tw.push(th.spin_temperature);
    }
    let (t, tw) = (block_average(&t), block_average(&tw));
    assert!((t.mean - 1.0).abs() < 4.0 * t.stderr, "T = {} ± {}", t.mean, t.stderr);
    assert!(
        (tw.mean - 1.0).abs() < 4.0 * tw.stderr,
        "T_spin = {} ± {}",
        tw.mean,
        tw.stderr
    );
    assert!(t.stderr < 0.005 && tw.stderr < 0.005, "too few samples: {t:?} {tw:?}");
}

#[test]
fn stable_at_high_friction_and_large_timestep() {
    // γ = 45 at dt = 0.08, where velocity Verlet blows up in its first step.
    let mut sim = sim3(6.0, true, [500, 148], 0.08, SplitOrder::Symmetric, 45.0);
    sim.run(300).unwrap();
    let th = sim.thermo();
    assert!(th.temperature > 0.8 && th.temperature < 1.2, "{th:?}");
    let mut vv = sim3(6.0, true, [500, 148], 0.08, SplitOrder::Symmetric, 45.0);
    vv.settings.integrator = Integrator::DpdVelocityVerlet { lambda: 0.5 };
    assert!(vv.run(50).is_err());
}
