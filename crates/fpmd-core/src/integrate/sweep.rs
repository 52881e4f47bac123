//! The exact pairwise splitting of friction and noise (docs/model.md §5, Shardlow-type).
//!
//! With positions frozen, the friction and noise of one pair move the contact velocity
//! `u = v_ij + (r_ij/2) × (ω_i + ω_j)` by `du = Mob · F dt`, with the pair mobility
//!
//! ```text
//! Mob = Mob_par e e + Mob_perp (1 - e e)
//! Mob_par  = 1/m_i + 1/m_j
//! Mob_perp = 1/m_i + 1/m_j + (r²/4) (1/I_i + 1/I_j)        (frozen spin: 1/I = 0)
//! ```
//!
//! T and Mob share the eigenbasis (e, ⊥), so each component n of u is an
//! Ornstein–Uhlenbeck process with rate `λ_n = f_n Mob_n` and stationary variance
//! `kT Mob_n`, stepped exactly over h:
//!
//! ```text
//! u_n' = u_n e^{-λ_n h} + sqrt(kT Mob_n (1 - e^{-2 λ_n h})) ξ_n
//! J    = (u' - u) / Mob          (component-wise)
//! v_i += J/m_i,  v_j -= J/m_j,  ω_i += -(r_ij × J)/(2 I_i),  ω_j += -(r_ij × J)/(2 I_j)
//! ```
//!
//! J is a pair impulse applied with the torque of docs/model.md §2, so linear and angular
//! momentum are conserved exactly, and the update is stable for any `γ h`.
//!
//! **Order of the sweep.** Pairs are updated one after another, so the result depends
//! on the order; the order is fixed, and chosen so that it can run in parallel: the
//! block order of [`crate::neighbor`], the same one the forces use. Two blocks of one
//! colour share no particle, so their updates commute, and the parallel sweep is
//! exactly the serial one, for any thread count.

use crate::boundary::SimBox;
use crate::domain::{Decomposition, Field, ShearRows};
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::model::{contact_velocity, pair_torque, radial_functions, Model, PairNormals};
use crate::neighbor::scan::within;
use crate::neighbor::{CellList, Pass, SharedMut};
use crate::rng::{Rng, Stream};
use crate::state::Particles;
use crate::virial::{outer_add, Tensor, Virial};

/// What a sweep reads besides the particles.
pub(crate) struct SweepContext<'a, D: Dim> {
    pub model: &'a Model,
    pub sim_box: &'a SimBox<D>,
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub seed: u64,
}

/// One sweep's noise and step.
pub(crate) struct Sweep {
    /// Sub-step h.
    pub h: f64,
    /// Step counter for the noise.
    pub step: u64,
    /// Stage for the noise.
    pub stage: u8,
}

/// Apply the exact pair update to every pair within its cutoff, in the fixed order
/// of [`CellList::for_each_block`]; return the friction and noise virial
/// `Σ r_ij ⊗ J_ij / h` if `want_virial`. The particles must be stored in the order the
/// cell list was built for.
pub(crate) fn sweep<D: Dim>(
    ctx: &SweepContext<'_, D>,
    cells: &CellList,
    p: &mut Particles<D>,
    s: Sweep,
    want_virial: bool,
    stress: Option<(&mut [Tensor], f64)>,
    mut decomposition: Option<&mut Decomposition>,
) -> Option<ExactVirial> {
    assert_eq!(cells.len(), p.len(), "cell list out of date");
    assert!(stress.as_ref().is_none_or(|(st, _)| st.len() == p.len()));
    let rng = Rng::new(ctx.seed, Stream::PairNoise);
    let Particles {
        positions,
        velocities,
        spins,
        types,
        tags,
        ..
    } = p;
    let fixed = Fixed {
        positions,
        types,
        tags,
        image: cells.needs_image(),
    };
    let (v, w) = (SharedMut::new(velocities), SharedMut::new(spins));
    let stress = stress
        .filter(|_| want_virial)
        .map(|(st, weight)| (SharedMut::new(st), weight));
    let mut fields = vec![Field::Vector(v), Field::Spin(w)];
    if let Some((st, _)) = &stress {
        fields.push(Field::Tensor(*st));
    }
    let mut total = {
        // SAFETY: `fold_blocks_hooked` calls the hook between colours only.
        let mut exchange = decomposition
            .as_deref_mut()
            .map(|d| unsafe { d.colour_hook::<D>(cells, &fields) });
        let hook = exchange.as_mut().map(|h| h as &mut dyn FnMut(usize, Pass));
        cells.fold_blocks_hooked::<D, ExactVirial, _, _, _>(
            ExactVirial::default,
            |total, block| {
                // SAFETY: a block writes only to its own cells' particles.
                unsafe {
                    sweep_block(
                        ctx,
                        &fixed,
                        block,
                        (v, w),
                        stress.as_ref(),
                        (&rng, &s, want_virial),
                        total,
                    )
                };
            },
            |total, part| total.merge(&part),
            hook,
        )
    };
    if let Some(d) = decomposition.filter(|_| cells.has_shear_rows()) {
        // The Lees–Edwards pass of a split system runs on rank 0 (`crate::domain`).
        let weight = stress.as_ref().map_or(1.0, |(_, w)| *w);
        if let Some(vir) = d.shear_rows_on_root::<D, ExactVirial>(
            cells,
            (fixed.positions, fixed.types, fixed.tags),
            (ctx.sim_box, ctx.model.max_cutoff),
            (&[], &fields),
            |rows| {
                let ShearRows { particles, written, .. } = rows;
                let local = Fixed {
                    positions: &particles.positions,
                    types: &particles.types,
                    tags: &particles.tags,
                    image: rows.cells.needs_image(),
                };
                let (vs, rest) = written.split_at_mut(1);
                let (ws, st) = rest.split_at_mut(1);
                let views = (SharedMut::new(vs[0].vectors()), SharedMut::new(ws[0].spins()));
                let st = st.first_mut().map(|t| (SharedMut::new(t.tensors()), weight));
                let mut total = ExactVirial::default();
                rows.cells.for_each_shear_row::<D>(|block| {
                    // SAFETY: one thread, and the arrays have a slot per particle.
                    unsafe {
                        sweep_block(
                            ctx,
                            &local,
                            block,
                            views,
                            st.as_ref(),
                            (&rng, &s, want_virial),
                            &mut total,
                        )
                    };
                });
                total
            },
        ) {
            total.merge(&vir);
        }
    }
    want_virial.then_some(total)
}

/// The pair updates of one block (or Lees–Edwards row), in order; its virial added
/// to `total` when wanted.
///
/// # Safety
/// No other thread may touch the block's particles meanwhile.
#[inline(always)]
unsafe fn sweep_block<D: Dim>(
    ctx: &SweepContext<'_, D>,
    fixed: &Fixed<'_, D>,
    block: &crate::neighbor::BlockPairs<D>,
    (v, w): (SharedMut<D::Vector>, SharedMut<D::Spin>),
    stress: Option<&(SharedMut<Tensor>, f64)>,
    (rng, s, want_virial): (&Rng, &Sweep, bool),
    total: &mut ExactVirial,
) {
    // The minimum-image test out of the candidate loop (most boxes need none).
    if fixed.image {
        sweep_rows::<D, true>(ctx, fixed, block, (v, w), stress, (rng, s, want_virial), total)
    } else {
        sweep_rows::<D, false>(ctx, fixed, block, (v, w), stress, (rng, s, want_virial), total)
    }
}

/// [`sweep_block`], with (`IMAGE`) or without the minimum image of each separation.
///
/// # Safety
/// As for [`sweep_block`].
#[inline(always)]
unsafe fn sweep_rows<D: Dim, const IMAGE: bool>(
    ctx: &SweepContext<'_, D>,
    fixed: &Fixed<'_, D>,
    block: &crate::neighbor::BlockPairs<D>,
    (v, w): (SharedMut<D::Vector>, SharedMut<D::Spin>),
    stress: Option<&(SharedMut<Tensor>, f64)>,
    (rng, s, want_virial): (&Rng, &Sweep, bool),
    total: &mut ExactVirial,
) {
    let (mut vir_d, mut vir_r) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
    for ((a0, a1), partners) in block.rows() {
        for i in a0..a1 {
            for cp in partners {
                let j0 = if cp.same { i + 1 } else { cp.range.0 };
                for j in j0..cp.range.1 {
                    pair_update::<D, IMAGE>(
                        ctx,
                        fixed,
                        (i, j),
                        (cp.shift, cp.vshift),
                        (v, w),
                        rng,
                        s,
                        want_virial,
                        (&mut vir_d, &mut vir_r),
                        stress,
                    );
                }
            }
        }
    }
    if want_virial {
        total.add(&Virial {
            dissipative: vir_d,
            random: vir_r,
            ..Virial::default()
        });
    }
}

/// What the sweep reads and never changes.
struct Fixed<'a, D: Dim> {
    positions: &'a [D::Vector],
    types: &'a [u32],
    tags: &'a [u32],
    image: bool,
}

/// The exact update of one pair (i, j), with j's image at `x_j + shift` moving at
/// `v_j + vshift`.
///
/// # Safety
/// No other thread may touch particles i and j meanwhile.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_update<D: Dim, const IMAGE: bool>(
    ctx: &SweepContext<'_, D>,
    fx: &Fixed<'_, D>,
    (i, j): (usize, usize),
    (shift, vshift): (D::Vector, D::Vector),
    (v, w): (SharedMut<D::Vector>, SharedMut<D::Spin>),
    rng: &Rng,
    s: &Sweep,
    want_virial: bool,
    (vir_d, vir_r): (&mut Tensor, &mut Tensor),
    stress: Option<&(SharedMut<Tensor>, f64)>,
) {
    let SweepContext {
        model,
        sim_box,
        inv_mass,
        inv_inertia,
        ..
    } = *ctx;
    let kt = model.kt;
    let mut rij = fx.positions[i] - fx.positions[j] - shift;
    let mut vshift = vshift;
    if IMAGE {
        let (d, crossings) = sim_box.minimum_image_sheared(rij);
        rij = d;
        vshift[0] += crossings as f64 * sim_box.shear_velocity();
    }
    let r2 = rij.dot(rij);
    // Most candidates lie beyond every cutoff: test against the largest before the
    // pair model is looked up.
    if !within(r2, model.max_cutoff * model.max_cutoff) {
        return;
    }
    let (ti, tj) = (fx.types[i] as usize, fx.types[j] as usize);
    let pm = model.pair(ti, tj);
    if pm.frictionless || r2 >= pm.cutoff * pm.cutoff {
        return;
    }
    // Orient the pair from the smaller tag to the larger: the noise belongs to it.
    // The image velocity shift belongs to j: `u_ij` has `-vshift`, `u_ji` has `+vshift`.
    let (i, j, ti, tj, rij, vshift) = if fx.tags[i] < fx.tags[j] {
        (i, j, ti, tj, rij, vshift)
    } else {
        (j, i, tj, ti, -rij, -vshift)
    };
    let r = r2.sqrt();
    let e = rij * (1.0 / r);
    let (imi, imj) = (inv_mass[ti], inv_mass[tj]);
    let (iii, iij) = (inv_inertia[ti], inv_inertia[tj]);
    let mob_par = imi + imj;
    let mob_perp = mob_par + 0.25 * r2 * (iii + iij);
    let (vi, vj) = (v.at(i), v.at(j));
    let (wi, wj) = (w.at(i), w.at(j));
    let u = contact_velocity::<D>(*vi - *vj - vshift, rij, *wi + *wj);
    let ue = u.dot(e);
    let upar = e * ue;
    let uperp = u - upar;
    // The noise: for a central pair only its component along e matters, a standard
    // normal of its own (one draw); otherwise D normals projected on e and across it.
    let (xpar, xperp) = if kt == 0.0 {
        (0.0, D::Vector::zero())
    } else {
        let x = PairNormals::<D>::draw(*rng, (s.step, s.stage), (fx.tags[i], fx.tags[j]), e, pm.central);
        let across = if pm.central {
            D::Vector::zero()
        } else {
            x.full - e * x.along
        };
        (x.along, across)
    };
    // Each component: u' - u = u (e^{-λh} - 1) + sqrt(kT Mob (1 - e^{-2λh})) ξ, from one
    // expm1: with m = e^{-λh} - 1, 1 - e^{-2λh} = -m (2 + m).
    let relax = |lam: f64, mob: f64| {
        let m = (-lam).exp_m1();
        (m, (kt * mob * (-m * (2.0 + m))).max(0.0).sqrt())
    };
    let (_, fpar, fperp) = radial_functions(pm, r);
    let (m, amp) = relax(fpar * mob_par * s.h, mob_par);
    let mut j_det = upar * (m / mob_par);
    let mut j_rand = e * (amp * xpar / mob_par);
    if !pm.central {
        let (m, amp) = relax(fperp * mob_perp * s.h, mob_perp);
        j_det += uperp * (m / mob_perp);
        j_rand += xperp * (amp / mob_perp);
    }
    let jimp = j_det + j_rand;
    *vi += jimp * imi;
    *vj -= jimp * imj;
    let torque = pair_torque::<D>(rij, jimp);
    *wi += torque * iii;
    *wj += torque * iij;
    if want_virial {
        let inv_h = 1.0 / s.h;
        for a in 0..D::D {
            for b in 0..D::D {
                vir_d[a][b] += rij[a] * j_det[b] * inv_h;
                vir_r[a][b] += rij[a] * j_rand[b] * inv_h;
            }
        }
        if let Some((st, weight)) = stress {
            let share = 0.5 * weight * inv_h;
            outer_add::<D>(st.at(i), rij, jimp, share);
            outer_add::<D>(st.at(j), rij, jimp, share);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};
    use crate::model::{Conservative, Dissipation, ModelSpec, PairSpec, ParticleType, Weight};

    /// A sweep of particles that the cell sort leaves in place (one cell).
    fn run_sweep<D: Dim>(
        ctx: &SweepContext<'_, D>,
        p: &mut Particles<D>,
        s: Sweep,
        want_virial: bool,
    ) -> Option<Virial> {
        let (cells, order) = CellList::sorted::<D>(&p.positions, &p.tags, ctx.sim_box, ctx.model.max_cutoff);
        assert!(order.iter().enumerate().all(|(k, &i)| k == i as usize));
        sweep(ctx, &cells, p, s, want_virial, None, None).map(|v| v.value())
    }

    fn ctx<'a, D: Dim>(
        model: &'a Model,
        sim_box: &'a SimBox<D>,
        inv_mass: &'a [f64],
        inv_inertia: &'a [f64],
        seed: u64,
    ) -> SweepContext<'a, D> {
        SweepContext {
            model,
            sim_box,
            inv_mass,
            inv_inertia,
            seed,
        }
    }

    fn two_type_model(d: usize, gamma: f64) -> Model {
        let pair = |a, b| PairSpec {
            types: (a, b),
            cutoff: 1.0,
            conservative: Conservative::None,
            dissipation: Dissipation::Friction {
                gamma_par: gamma,
                gamma_perp: 0.7 * gamma,
                weight_par: Weight::Power { s: 2.0 },
                weight_perp: Weight::Power { s: 1.0 },
            },
        };
        Model::new(&ModelSpec {
            dimension: d,
            kt: 1.3,
            number_density: 1.0,
            types: vec![
                ParticleType {
                    name: "a".into(),
                    mass: 1.0,
                    inertia: Some(0.1),
                },
                ParticleType {
                    name: "b".into(),
                    mass: 3.0,
                    inertia: Some(0.5),
                },
            ],
            pairs: vec![pair(0, 0), pair(0, 1), pair(1, 1)],
        })
        .unwrap()
    }

    /// One pair update of unequal particles leaves the Maxwell distributions of v_i,
    /// v_j, ω_i, ω_j (and their independence) unchanged, for a moderate and a very
    /// large γh.
    fn invariance<D: Dim>(gamma_h: f64) {
        let model = two_type_model(D::D, 1.0);
        let kt = model.kt;
        let mut lengths = D::Vector::zero();
        for k in 0..D::D {
            lengths[k] = 10.0;
        }
        let b = SimBox::<D>::new(lengths, [false; 3]);
        let mut p = Particles::<D>::new(2);
        p.types = vec![0, 1];
        for k in 0..D::D {
            p.positions[0][k] = 5.0;
            p.positions[1][k] = 5.0;
        }
        p.positions[1][0] += 0.3;
        p.positions[1][1] += 0.25;
        let inv_m = [1.0, 1.0 / 3.0];
        let inv_i = [10.0, 2.0];
        let draw = Rng::new(9, Stream::InitialVelocities);
        let samples = 60_000u32;
        // Sums of squares for each velocity/spin component, and one cross moment.
        let ncomp = 2 * D::D + 2 * D::SPIN_DOF;
        let mut s2 = vec![0.0; ncomp];
        let mut cross = 0.0;
        for k in 0..samples {
            let x = draw.particle_normals(k as u64, 0, 0, 0);
            let y = draw.particle_normals(k as u64, 1, 0, 0);
            let z = draw.particle_normals(k as u64, 2, 0, 0);
            for c in 0..D::D {
                p.velocities[0][c] = x[c] * (kt * inv_m[0]).sqrt();
                p.velocities[1][c] = y[c] * (kt * inv_m[1]).sqrt();
            }
            for c in 0..D::SPIN_DOF {
                p.spins[0][c] = z[c] * (kt * inv_i[0]).sqrt();
                p.spins[1][c] = draw.particle_normals(k as u64, 3, 0, 0)[c] * (kt * inv_i[1]).sqrt();
            }
            run_sweep(
                &ctx(&model, &b, &inv_m, &inv_i, 5),
                &mut p,
                Sweep {
                    h: gamma_h,
                    step: k as u64,
                    stage: 1,
                },
                false,
            );
            let mut c = 0;
            for i in 0..2 {
                for a in 0..D::D {
                    s2[c] += p.velocities[i][a] * p.velocities[i][a] / (kt * inv_m[i]);
                    c += 1;
                }
                for a in 0..D::SPIN_DOF {
                    s2[c] += p.spins[i][a] * p.spins[i][a] / (kt * inv_i[i]);
                    c += 1;
                }
            }
            cross += p.velocities[0][0] * p.velocities[1][0] / (kt * (inv_m[0] * inv_m[1]).sqrt());
        }
        let m = samples as f64;
        // Each normalised square has mean 1 and variance 2: standard error sqrt(2/m).
        let tol = 4.0 * (2.0 / m).sqrt();
        for (c, s) in s2.iter().enumerate() {
            assert!(
                (s / m - 1.0).abs() < tol,
                "D={} γh={gamma_h} component {c}: {}",
                D::D,
                s / m
            );
        }
        assert!((cross / m).abs() < 4.0 / m.sqrt(), "correlation {}", cross / m);
        // The pair interacts: the last update changed the velocities it was given.
        let mut again = p.clone();
        run_sweep(
            &ctx(&model, &b, &inv_m, &inv_i, 5),
            &mut again,
            Sweep {
                h: gamma_h,
                step: 0,
                stage: 2,
            },
            false,
        );
        assert_ne!(again.velocities, p.velocities);
    }

    #[test]
    fn one_pair_update_keeps_the_maxwell_distribution() {
        invariance::<D3>(0.7);
        invariance::<D3>(200.0);
        invariance::<D2>(0.7);
        invariance::<D2>(200.0);
    }

    #[test]
    fn a_pair_update_relaxes_the_contact_velocity_without_noise() {
        // kT = 0 and γh → ∞: the contact velocity goes to zero along e and across it.
        let mut model = two_type_model(3, 1.0);
        model.kt = 0.0;
        let b = SimBox::<D3>::new(Vect([10.0; 3]), [false; 3]);
        let mut p = Particles::<D3>::new(2);
        p.types = vec![0, 1];
        p.positions[0] = Vect([5.0, 5.0, 5.0]);
        p.positions[1] = Vect([5.4, 5.2, 5.1]);
        p.velocities[0] = Vect([0.3, -1.0, 0.2]);
        p.spins[0] = Vect([1.0, 0.5, -2.0]);
        p.spins[1] = Vect([-0.4, 0.1, 0.3]);
        let (inv_m, inv_i) = ([1.0, 1.0 / 3.0], [10.0, 2.0]);
        let mom0 = p.velocities[0] * 1.0 + p.velocities[1] * 3.0;
        run_sweep(
            &ctx(&model, &b, &inv_m, &inv_i, 1),
            &mut p,
            Sweep {
                h: 1e4,
                step: 0,
                stage: 1,
            },
            false,
        );
        let rij = p.positions[0] - p.positions[1];
        let u = p.velocities[0] - p.velocities[1] + D3::cross_vs(rij * 0.5, p.spins[0] + p.spins[1]);
        assert!(u.norm() < 1e-12, "{u:?}");
        let mom1 = p.velocities[0] * 1.0 + p.velocities[1] * 3.0;
        assert!((mom1 - mom0).norm() < 1e-14);
    }
}
