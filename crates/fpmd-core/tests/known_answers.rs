//! Known answers: pair forces and torques worked out by hand (docs/model.md §2), the three
//! ways of stating a model resolving to the same frictions (docs/model.md §4), the
//! smoothed-particle correspondence (Español 1997, eq. corres) and the Lucy-kernel
//! example of inconsistent thermal noise.

mod common;

use common::*;
use fpmd_core::math::{Vect, D2, D3};
use fpmd_core::model::{pair_force, pair_torque, PairModel};
use fpmd_core::prelude::*;
use std::f64::consts::PI;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn assert_vec_close<const N: usize>(got: Vect<N>, want: [f64; N], tol: f64, what: &str) {
    for k in 0..N {
        assert!(
            close(got.0[k], want[k], tol),
            "{what}[{k}]: got {:?}, want {want:?}",
            got.0
        );
    }
}

/// The pair model of the hand calculations: DPD repulsion a = 10, friction form
/// γ_par = 4, γ_perp = 2 with weights (1 - r)^2, cutoff 1.
fn hand_model(dimension: usize) -> PairModel {
    pair_model(dimension, 0.0, Conservative::Dpd { a: 10.0 }, friction(4.0, 2.0))
}

// Hand calculation, 3D. r_ij = (0.3, 0.4, 0), r = 0.5, e = (0.6, 0.8, 0).
//   w = (1 - 0.5)^2 = 0.25, so f_par = 4 w = 1, f_perp = 2 w = 0.5;  F^C = a (1 - r) e = 5 e = (3, 4, 0).
//   v_ij = (1, -1, 0.5), ω_i + ω_j = (1, 0, 2).
//   (r_ij/2) × (ω_i + ω_j) = (0.15, 0.2, 0) × (1, 0, 2) = (0.2·2 - 0, 0 - 0.15·2, 0 - 0.2·1) = (0.4, -0.3, -0.2)
//   u = (1.4, -1.3, 0.3),  u·e = 0.84 - 1.04 = -0.2
//   F^D = -f_par (u·e) e - f_perp (u - (u·e) e) = 0.2 e - 0.5 (u + 0.2 e) = 0.1 e - 0.5 u
//       = (0.06 - 0.7, 0.08 + 0.65, -0.15) = (-0.64, 0.73, -0.15)
//   F = F^C + F^D = (2.36, 4.73, -0.15)
//   r_ij × F = (0.4·(-0.15) - 0, 0 - 0.3·(-0.15), 0.3·4.73 - 0.4·2.36) = (-0.06, 0.045, 0.475)
//   N = -(r_ij × F)/2 = (0.03, -0.0225, -0.2375)
const F_C_3D: [f64; 3] = [3.0, 4.0, 0.0];
const F_D_3D: [f64; 3] = [-0.64, 0.73, -0.15];
const F_3D: [f64; 3] = [2.36, 4.73, -0.15];
const N_3D: [f64; 3] = [0.03, -0.0225, -0.2375];

// Hand calculation, 2D: the same numbers in the plane, with a × ω = (a_y ω, -a_x ω).
//   r_ij = (0.3, 0.4), v_ij = (1, -1), ω_i + ω_j = 2.
//   (r_ij/2) × 2 = (0.2·2, -0.15·2) = (0.4, -0.3),  u = (1.4, -1.3),  u·e = -0.2
//   F^D = 0.1 e - 0.5 u = (-0.64, 0.73),  F = (2.36, 4.73)
//   N = -(0.3·4.73 - 0.4·2.36)/2 = -0.2375
const F_2D: [f64; 2] = [2.36, 4.73];
const N_2D: f64 = -0.2375;

#[test]
fn pair_force_and_torque_by_hand_3d() {
    let pm = hand_model(3);
    let noise = noise_source(1, 0, 0.0, NoiseForm::Projected);
    let rij = Vect([0.3, 0.4, 0.0]);
    let t = pair_force::<D3>(
        &pm,
        rij,
        rij.dot(rij),
        Vect([1.0, -1.0, 0.5]),
        Vect([1.0, 0.0, 2.0]),
        &noise,
        0,
        1,
    );
    assert_vec_close(t.conservative, F_C_3D, 1e-14, "F^C");
    assert_vec_close(t.dissipative, F_D_3D, 1e-14, "F^D");
    assert_eq!(t.random, Vect([0.0; 3]), "no noise at scale 0");
    assert_vec_close(t.total(), F_3D, 1e-14, "F");
    assert_vec_close(pair_torque::<D3>(rij, t.total()), N_3D, 1e-14, "N");
}

#[test]
fn pair_force_and_torque_by_hand_2d() {
    let pm = hand_model(2);
    let noise = noise_source(1, 0, 0.0, NoiseForm::Projected);
    let rij = Vect([0.3, 0.4]);
    let t = pair_force::<D2>(&pm, rij, rij.dot(rij), Vect([1.0, -1.0]), Vect([2.0]), &noise, 0, 1);
    assert_vec_close(t.conservative, [3.0, 4.0], 1e-14, "F^C");
    assert_vec_close(t.dissipative, [-0.64, 0.73], 1e-14, "F^D");
    assert_vec_close(t.total(), F_2D, 1e-14, "F");
    assert_vec_close(pair_torque::<D2>(rij, t.total()), [N_2D], 1e-14, "N");
}

/// The same two pairs through the whole force loop of a `Simulation`: the force on
/// particle 0 is F, on particle 1 it is -F, and both feel the torque N.
#[test]
fn simulation_force_loop_reproduces_the_hand_calculation() {
    let kt = 0.0;
    let types = one_type(1.0, Some(0.1));
    let spec3 = model_spec(
        3,
        kt,
        3.0,
        types.clone(),
        Conservative::Dpd { a: 10.0 },
        friction(4.0, 2.0),
    );
    let mut p = Particles::<D3>::new(2);
    // r_01 = (0.3, 0.4, 0); v_01 = (1, -1, 0.5); ω_0 + ω_1 = (1, 0, 2).
    p.positions = vec![Vect([1.3, 1.4, 1.0]), Vect([1.0, 1.0, 1.0])];
    p.velocities = vec![Vect([1.2, -0.9, 0.2]), Vect([0.2, 0.1, -0.3])];
    p.spins = vec![Vect([0.5, -0.25, 1.5]), Vect([0.5, 0.25, 0.5])];
    let b = SimBox::<D3>::new(Vect([3.0, 3.0, 3.0]), [false; 3]);
    let sim = Simulation::new(
        Model::new(&spec3).unwrap(),
        b,
        p,
        settings(0.01, 0.5, NoiseForm::Projected, 1),
    );
    let idx = sim.particles.index_by_tag();
    let (f0, f1) = (sim.forces()[idx[0]], sim.forces()[idx[1]]);
    assert_vec_close(f0, F_3D, 1e-13, "F on 0");
    assert_vec_close(f1, F_3D.map(|x| -x), 1e-13, "F on 1");
    assert_vec_close(sim.torques()[idx[0]], N_3D, 1e-13, "N on 0");
    assert_vec_close(sim.torques()[idx[1]], N_3D, 1e-13, "N on 1");

    let spec2 = model_spec(2, kt, 3.0, types, Conservative::Dpd { a: 10.0 }, friction(4.0, 2.0));
    let mut p = Particles::<D2>::new(2);
    p.positions = vec![Vect([1.3, 1.4]), Vect([1.0, 1.0])];
    p.velocities = vec![Vect([1.2, -0.9]), Vect([0.2, 0.1])];
    p.spins = vec![Vect([1.5]), Vect([0.5])];
    let b = SimBox::<D2>::new(Vect([3.0, 3.0]), [false; 3]);
    let sim = Simulation::new(
        Model::new(&spec2).unwrap(),
        b,
        p,
        settings(0.01, 0.5, NoiseForm::Projected, 1),
    );
    let idx = sim.particles.index_by_tag();
    assert_vec_close(sim.forces()[idx[0]], F_2D, 1e-13, "F on 0 (2D)");
    assert_vec_close(sim.forces()[idx[1]], F_2D.map(|x| -x), 1e-13, "F on 1 (2D)");
    assert_vec_close(sim.torques()[idx[0]], [N_2D], 1e-13, "N on 0 (2D)");
    assert_vec_close(sim.torques()[idx[1]], [N_2D], 1e-13, "N on 1 (2D)");
}

/// The projected noise by hand: with ξ the pair's four normals (the first D used),
/// `F~ = s sqrt(2kT/dt) [sqrt(f_par) (ξ·e) e + sqrt(f_perp) (ξ - (ξ·e) e)]`, s = +1
/// when tag_i < tag_j and -1 otherwise.
#[test]
fn projected_noise_by_hand() {
    let pm = hand_model(3);
    let scale = (2.0 * 1.0 / 0.01f64).sqrt();
    let noise = noise_source(99, 17, scale, NoiseForm::Projected);
    let rij = Vect([0.3, 0.4, 0.0]);
    let e = [0.6, 0.8, 0.0];
    let xi = noise.rng.pair_normals(17, 0, 0, 3, 8);
    let xe = xi[0] * e[0] + xi[1] * e[1] + xi[2] * e[2];
    let (apar, aperp) = (1.0f64.sqrt(), 0.5f64.sqrt());
    let want: [f64; 3] = std::array::from_fn(|k| scale * (apar * xe * e[k] + aperp * (xi[k] - xe * e[k])));
    let zero = Vect([0.0; 3]);
    let t = pair_force::<D3>(&pm, rij, 0.25, zero, zero, &noise, 3, 8);
    assert_vec_close(t.random, want, 1e-12, "F~ (3 < 8)");
    // Seen from the other particle: e flips and the sign flips.
    let t = pair_force::<D3>(&pm, -rij, 0.25, zero, zero, &noise, 8, 3);
    assert_vec_close(t.random, want.map(|x| -x), 1e-12, "F~ (8 > 3)");
}

/// Friction form with weights (1 - r/r_c)^2 and the noise-amplitude form with
/// Ã = 0, B̃² = D T_par, C̃² = 2 T_perp on amplitude weights (1 - r/r_c)^1 (the
/// amplitudes enter squared) resolve to the same frictions and noise, when
/// `γ m = σ² m² / (2 kT)` matches. Mass m = 2 and kT = 1.5 so that neither is 1.
#[test]
fn friction_and_noise_amplitude_forms_resolve_to_the_same_model() {
    let (m, kt, sigma) = (2.0, 1.5, 1.5);
    let gamma_m = sigma * sigma * m * m / (2.0 * kt); // = 3
    assert!(close(gamma_m, 3.0, 1e-15));
    let (gamma_par, gamma_perp) = (4.5, 3.0);
    for d in [2usize, 3] {
        let df = d as f64;
        let fric = model_spec(
            d,
            kt,
            3.0,
            one_type(m, Some(0.1)),
            Conservative::None,
            friction(gamma_par, gamma_perp),
        );
        // f_par = γm T_par = γm B̃²/D and f_perp = γm T_perp = γm C̃²/2, with B̃ = b w1, C̃ = c w1.
        let b = (df * gamma_par / gamma_m).sqrt();
        let c = (2.0 * gamma_perp / gamma_m).sqrt();
        let amp = |amplitude: f64| Amplitude {
            amplitude,
            weight: Weight::Power { s: 1.0 },
        };
        let noise = Dissipation::NoiseAmplitudes {
            sigma,
            a_tilde: amp(0.0),
            b_tilde: amp(b),
            c_tilde: amp(c),
        };
        let nois = model_spec(d, kt, 3.0, one_type(m, Some(0.1)), Conservative::None, noise);
        let (mf, mn) = (Model::new(&fric).unwrap(), Model::new(&nois).unwrap());
        let (pf, pn) = (mf.pair(0, 0), mn.pair(0, 0));
        assert_eq!((pf.form, pn.form), ("friction", "noise"));
        assert!(!pf.central && !pn.central);
        for r in [0.05, 0.2, 0.37, 0.5, 0.81, 0.99] {
            let w2 = (1.0 - r) * (1.0 - r);
            let (fpar, fperp) = (gamma_par * w2, gamma_perp * w2);
            for (name, p) in [("friction", pf), ("noise", pn)] {
                let tol = 1e-12 * gamma_par;
                assert!(
                    close(p.friction_par.value(r, 1.0), fpar, tol),
                    "{name} D={d} r={r}: f_par"
                );
                assert!(
                    close(p.friction_perp.value(r, 1.0), fperp, tol),
                    "{name} D={d} r={r}: f_perp"
                );
                // The literal-noise amplitudes: (ã², b̃², c̃²) = (0, D f_par, 2 f_perp).
                let nsq: Vec<f64> = p.noise_squared.iter().map(|q| q.value(r, 1.0)).collect();
                assert!(close(nsq[0], 0.0, tol), "{name} D={d} r={r}: ã²");
                assert!(close(nsq[1], df * fpar, tol), "{name} D={d} r={r}: b̃²");
                assert!(close(nsq[2], 2.0 * fperp, tol), "{name} D={d} r={r}: c̃²");
            }
        }
        // And the pair forces agree, random part included (same numbers, same amplitudes).
        let mut rnd = Uniforms::new(5);
        let scale = (2.0 * kt / 0.01f64).sqrt();
        for form in [NoiseForm::Projected, NoiseForm::Matrix] {
            let ns = noise_source(3, 11, scale, form);
            for _ in 0..50 {
                if d == 3 {
                    let rij: Vect<3> = rnd.vector(0.55);
                    let (v, w): (Vect<3>, Vect<3>) = (rnd.vector(2.0), rnd.vector(2.0));
                    let a = pair_force::<D3>(pf, rij, rij.dot(rij), v, w, &ns, 4, 9);
                    let b = pair_force::<D3>(pn, rij, rij.dot(rij), v, w, &ns, 4, 9);
                    let tol = 1e-12 * (1.0 + a.dissipative.norm() + a.random.norm());
                    assert!((a.dissipative - b.dissipative).norm() < tol, "{form:?}: {a:?} vs {b:?}");
                    assert!((a.random - b.random).norm() < tol, "{form:?}: {a:?} vs {b:?}");
                    assert!(a.random.norm() > 0.0);
                } else {
                    let rij: Vect<2> = rnd.vector(0.7);
                    let (v, w): (Vect<2>, Vect<1>) = (rnd.vector(2.0), rnd.vector(2.0));
                    let a = pair_force::<D2>(pf, rij, rij.dot(rij), v, w, &ns, 4, 9);
                    let b = pair_force::<D2>(pn, rij, rij.dot(rij), v, w, &ns, 4, 9);
                    let tol = 1e-12 * (1.0 + a.dissipative.norm() + a.random.norm());
                    assert!((a.dissipative - b.dissipative).norm() < tol, "{form:?}: {a:?} vs {b:?}");
                    assert!((a.random - b.random).norm() < tol, "{form:?}: {a:?} vs {b:?}");
                    assert!(a.random.norm() > 0.0);
                }
            }
        }
    }
}

/// The noise-amplitude form with Ã, B̃, C̃ all non-zero and of different ranges,
/// against eq. AB: `f_par = γm [Ã²(1 - 1/D) + B̃²/D]`, `f_perp = γm (Ã² + C̃²)/2`,
/// `γ m = σ² m² / (2 kT)`; and the noise-amplitude form needs kT > 0.
#[test]
fn noise_amplitude_form_follows_eq_ab() {
    let (m, kt, sigma) = (1.4, 0.8, 2.2);
    let gm = sigma * sigma * m * m / (2.0 * kt);
    let dis = Dissipation::NoiseAmplitudes {
        sigma,
        a_tilde: Amplitude {
            amplitude: 0.9,
            weight: Weight::Power { s: 1.0 },
        },
        b_tilde: Amplitude {
            amplitude: 1.7,
            weight: Weight::Power { s: 0.5 },
        },
        c_tilde: Amplitude {
            amplitude: 0.6,
            weight: Weight::Power { s: 1.5 },
        },
    };
    for d in [2usize, 3] {
        let df = d as f64;
        let spec = model_spec(d, kt, 3.0, one_type(m, None), Conservative::None, dis.clone());
        let model = Model::new(&spec).unwrap();
        let p = model.pair(0, 0);
        for r in [0.1, 0.33, 0.6, 0.9] {
            let x = 1.0 - r;
            let (a2, b2, c2) = (0.81 * x * x, 1.7 * 1.7 * x, 0.36 * x * x * x);
            let fpar = gm * (a2 * (1.0 - 1.0 / df) + b2 / df);
            let fperp = gm * (a2 + c2) / 2.0;
            assert!(close(p.friction_par.value(r, 1.0), fpar, 1e-12 * gm), "D={d} r={r}");
            assert!(close(p.friction_perp.value(r, 1.0), fperp, 1e-12 * gm), "D={d} r={r}");
            let nsq: Vec<f64> = p.noise_squared.iter().map(|q| q.value(r, 1.0)).collect();
            for (got, want) in nsq.iter().zip([gm * a2, gm * b2, gm * c2]) {
                assert!(close(*got, want, 1e-12 * gm), "D={d} r={r}: {nsq:?}");
            }
        }
        let cold = model_spec(d, 0.0, 3.0, one_type(m, None), Conservative::None, dis.clone());
        let err = Model::new(&cold).unwrap_err();
        assert!(err.0.contains("kT > 0"), "{}", err.0);
    }
}

/// The Lucy kernel `W = 105/(16π h³)(1 + 3q)(1 - q)³` and its derivatives, by hand:
/// `dW/dr = norm (-12 q (1-q)²)/h`, `d²W/dr² = norm (-12 (1-q)(1-3q))/h²`.
fn lucy_3d(r: f64, h: f64) -> (f64, f64, f64) {
    let norm = 105.0 / (16.0 * PI * h * h * h);
    let q = r / h;
    let w = norm * (1.0 + 3.0 * q) * (1.0 - q).powi(3);
    let w1 = norm * (-12.0 * q * (1.0 - q).powi(2)) / h;
    let w2 = norm * (-12.0 * (1.0 - q) * (1.0 - 3.0 * q)) / (h * h);
    (w, w1, w2)
}

/// The smoothed-particle form against eq. corres (docs/model.md §4), 3D:
/// `V = 2 p0 W/(m n0²)`, `γmA = [η W'' + (2η + ζ + η/3) W'/r]/(m n0²)`,
/// `γmB = (ζ + η/3)(W'' - W'/r)/(m n0²)`, `f_perp = γmA`, `f_par = γm(A + B)`.
#[test]
fn smoothed_particle_form_matches_corres() {
    let (eta, zeta, p0, n0, m, h) = (1.3, 0.4, 0.7, 2.5, 1.2, 1.5);
    let spec = ModelSpec {
        dimension: 3,
        kt: 0.0,
        number_density: 3.0, // overridden by n0 = 2.5 below
        types: one_type(m, Some(0.1)),
        pairs: vec![PairSpec {
            types: (0, 0),
            cutoff: h,
            conservative: Conservative::Smoothed {
                pressure: p0,
                kernel: Weight::Lucy,
                number_density: Some(n0),
            },
            dissipation: Dissipation::Smoothed {
                eta,
                zeta,
                kernel: Weight::Lucy,
                number_density: Some(n0),
            },
        }],
    };
    let model = Model::new(&spec).unwrap();
    let p = model.pair(0, 0);
    assert_eq!(p.form, "smoothed");
    let c = 1.0 / (m * n0 * n0);
    for k in 1..10 {
        let r = h * k as f64 / 10.0;
        let (w, w1, w2) = lucy_3d(r, h);
        let gma = c * (eta * w2 + (2.0 * eta + zeta + eta / 3.0) * w1 / r);
        let gmb = c * (zeta + eta / 3.0) * (w2 - w1 / r);
        let scale = c * (eta + zeta) * 105.0 / (16.0 * PI * h.powi(5)) * 12.0;
        let tol = 1e-10 * scale;
        assert!(
            close(p.friction_perp.value(r, h), gma, tol),
            "r={r}: f_perp {} vs {gma}",
            p.friction_perp.value(r, h)
        );
        assert!(close(p.friction_par.value(r, h), gma + gmb, tol), "r={r}: f_par");
        let v = 2.0 * p0 * w * c;
        let f = -2.0 * p0 * w1 * c;
        assert!(
            close(p.potential(r), v, 1e-12 * (1.0 + v.abs())),
            "r={r}: V {} vs {v}",
            p.potential(r)
        );
        assert!(
            close(p.conservative.force.value(r, h), f, 1e-12 * (1.0 + f.abs())),
            "r={r}: F^C"
        );
    }
    // With kT = 0 this model runs (no noise), although T(r) is not positive.
    assert!(!p.negative_friction_ranges().is_empty());
}

fn lucy_spec(kt: f64, h: f64) -> ModelSpec {
    ModelSpec {
        dimension: 3,
        kt,
        number_density: 3.0,
        types: one_type(1.0, Some(0.1)),
        pairs: vec![PairSpec {
            types: (0, 0),
            cutoff: h,
            conservative: Conservative::None,
            dissipation: Dissipation::Smoothed {
                eta: 1.0,
                zeta: 0.0,
                kernel: Weight::Lucy,
                number_density: None,
            },
        }],
    }
}

/// docs/model.md §4: the Lucy kernel with η = 1, ζ = 0 has A(r) = T_perp(r) < 0 on
/// 0 < r < 0.625 h. By hand, with W'' ∝ -12(1-q)(1-3q), W'/r ∝ -12(1-q)²:
/// `f_perp ∝ -12(1-q)[(1-3q) + (7/3)(1-q)] = -12(1-q)(10/3 - 16q/3)`, negative for
/// q < 10/16 = 0.625; `f_par ∝ -12(1-q)[(4/3)(1-3q) + 2(1-q)] = -12(1-q)(10/3 - 6q)`,
/// negative for q < 5/9. Thermal noise must be refused with a message naming the
/// range; kT = 0 must resolve.
#[test]
fn lucy_kernel_refuses_thermal_noise_and_names_the_range() {
    for h in [1.0, 2.0] {
        let err = Model::new(&lucy_spec(1.0, h)).unwrap_err().0;
        assert!(err.contains("T_perp"), "{err}");
        assert!(err.contains("0.625"), "h={h}: {err}");
        assert!(err.contains(&format!("{:.3}", 0.625 * h)), "h={h}: {err}");
        assert!(err.contains(&format!("{:.3}", 5.0 / 9.0 * h)), "h={h}: {err}");
        let model = Model::new(&lucy_spec(0.0, h)).expect("kT = 0 resolves");
        let ranges = model.pair(0, 0).negative_friction_ranges();
        let perp: Vec<_> = ranges.iter().filter(|x| x.0 == "T_perp").collect();
        let par: Vec<_> = ranges.iter().filter(|x| x.0 == "T_par").collect();
        assert_eq!((perp.len(), par.len()), (1, 1), "{ranges:?}");
        assert!(
            close(perp[0].1, 0.0, 1e-6 * h) && close(perp[0].2, 0.625 * h, 1e-6 * h),
            "{ranges:?}"
        );
        assert!(
            close(par[0].1, 0.0, 1e-6 * h) && close(par[0].2, 5.0 / 9.0 * h, 1e-6 * h),
            "{ranges:?}"
        );
    }
    // A consistent model reports no range.
    let ok = pair_model(3, 1.0, Conservative::None, friction(4.5, 4.5));
    assert!(ok.negative_friction_ranges().is_empty());
}

/// The friction only dissipates: `F^D · u = -f_par (u·e)² - f_perp |u_⊥|² ≤ 0`.
#[test]
fn friction_power_is_negative() {
    let pm = hand_model(3);
    let noise = noise_source(1, 0, 0.0, NoiseForm::Projected);
    let mut rnd = Uniforms::new(11);
    for _ in 0..1000 {
        let rij: Vect<3> = rnd.vector(0.57);
        let r2 = rij.dot(rij);
        if r2 >= 1.0 {
            continue;
        }
        let (v, w): (Vect<3>, Vect<3>) = (rnd.vector(3.0), rnd.vector(3.0));
        let t = pair_force::<D3>(&pm, rij, r2, v, w, &noise, 0, 1);
        let r = r2.sqrt();
        let e = rij * (1.0 / r);
        let u = v + D3::cross_vs(rij * 0.5, w);
        let w2 = (1.0 - r) * (1.0 - r);
        let (ue, uperp) = (u.dot(e), u - e * u.dot(e));
        let want = -4.0 * w2 * ue * ue - 2.0 * w2 * uperp.dot(uperp);
        let got = t.dissipative.dot(u);
        assert!(got <= 0.0);
        assert!(close(got, want, 1e-12 * (1.0 + want.abs())), "{got} vs {want}");
    }
}

/// Standard DPD (Groot & Warren) is the special case T_perp = 0: the pair force is
/// central, spins do not enter it, and `V = a r_c (1 - r/r_c)²/2`.
#[test]
fn standard_dpd_is_central_and_ignores_spins() {
    let pm = pair_model(3, 1.0, Conservative::Dpd { a: 25.0 }, friction(4.5, 0.0));
    assert!(pm.central);
    let noise = noise_source(8, 3, (2.0f64 / 0.04).sqrt(), NoiseForm::Projected);
    let mut rnd = Uniforms::new(12);
    for _ in 0..200 {
        let rij: Vect<3> = rnd.vector(0.57);
        let r2 = rij.dot(rij);
        if r2 >= 1.0 {
            continue;
        }
        let v: Vect<3> = rnd.vector(2.0);
        let a = pair_force::<D3>(&pm, rij, r2, v, rnd.vector(5.0), &noise, 2, 7);
        let b = pair_force::<D3>(&pm, rij, r2, v, Vect([0.0; 3]), &noise, 2, 7);
        assert_eq!(
            (a.conservative, a.dissipative, a.random),
            (b.conservative, b.dissipative, b.random)
        );
        // Central: parallel to e, so no torque on the spins (to round-off).
        let n = pair_torque::<D3>(rij, a.total());
        assert!(n.norm() < 1e-14 * (1.0 + a.total().norm()), "{n:?}");
        let r = r2.sqrt();
        assert!(close(pm.potential(r), 25.0 * (1.0 - r) * (1.0 - r) / 2.0, 1e-12));
    }
    assert_eq!(pm.potential(1.0), 0.0);
}
