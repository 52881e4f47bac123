//! The exact pairwise splitting of friction and noise (MODEL.md §5, Shardlow-type).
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
//! J is a pair impulse applied with the torque of MODEL.md §2, so linear and angular
//! momentum are conserved exactly, and the update is stable for any `γ h`.
//!
//! **Order of the sweep.** Pairs are updated one after another, so the result depends
//! on the order; the order is fixed, and chosen so that it can run in parallel. The box
//! is cut into cells of edge ≥ the largest cutoff, with an even number (≥ 4) of cells
//! along each periodic axis, or a single cell. A pair belongs to the 2×…×2 block of
//! cells whose lowest corner is the per-axis minimum of its two cells. Blocks are
//! coloured by the parity of their corner (2^D colours): two blocks of one colour
//! share no cell, so they share no particle, and their updates commute. The sweep runs
//! colour by colour, blocks of a colour in parallel, pairs within a block in a fixed
//! order. The parallel sweep is therefore exactly the serial one, for any thread count.

use crate::forces::{Tensor, Virial};
use crate::math::{Dim, VectorOps};
use crate::model::Model;
use crate::rng::{Rng, Stream};
use crate::system::{Particles, SimBox};
use rayon::prelude::*;

/// The block grid of the sweep.
struct SweepGrid {
    counts: [usize; 3],
    origin: [f64; 3],
    inv_size: [f64; 3],
    periodic: [bool; 3],
}

impl SweepGrid {
    fn new<D: Dim>(positions: &[D::Vector], sim_box: &SimBox<D>, cutoff: f64) -> Self {
        let mut g = SweepGrid {
            counts: [1; 3],
            origin: [0.0; 3],
            inv_size: [0.0; 3],
            periodic: [false; 3],
        };
        for k in 0..D::D {
            let (lo, extent) = if sim_box.periodic[k] {
                (0.0, sim_box.lengths[k])
            } else {
                let lo = positions.iter().map(|x| x[k]).fold(f64::INFINITY, f64::min);
                let hi = positions.iter().map(|x| x[k]).fold(f64::NEG_INFINITY, f64::max);
                if positions.is_empty() {
                    (0.0, 1.0)
                } else {
                    (lo, (hi - lo).max(cutoff) * (1.0 + 1e-12))
                }
            };
            let cap = (positions.len() as f64).powf(1.0 / D::D as f64).max(1.0);
            let mut n = (extent / cutoff).floor().clamp(1.0, cap) as usize;
            if sim_box.periodic[k] {
                n -= n % 2;
                if n < 4 {
                    n = 1;
                }
            }
            g.counts[k] = n.max(1);
            g.origin[k] = lo;
            g.inv_size[k] = g.counts[k] as f64 / extent;
            g.periodic[k] = sim_box.periodic[k] && g.counts[k] > 1;
        }
        g
    }

    fn cell_of<D: Dim>(&self, x: D::Vector) -> [usize; 3] {
        let mut c = [0; 3];
        for k in 0..D::D {
            let v = ((x[k] - self.origin[k]) * self.inv_size[k]).floor();
            c[k] = (v.max(0.0) as usize).min(self.counts[k] - 1);
        }
        c
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.counts[1] + c[1]) * self.counts[0] + c[0]
    }

    /// The cell `corner + offset`, or None past an open edge.
    fn shifted(&self, corner: [usize; 3], offset: [usize; 3]) -> Option<usize> {
        let mut c = corner;
        for k in 0..3 {
            if offset[k] == 0 {
                continue;
            }
            if self.counts[k] == 1 {
                return None;
            }
            c[k] += 1;
            if c[k] == self.counts[k] {
                if self.periodic[k] {
                    c[k] = 0;
                } else {
                    return None;
                }
            }
        }
        Some(self.index(c))
    }
}

/// What a sweep reads besides the particles.
pub(crate) struct SweepContext<'a, D: Dim> {
    pub model: &'a Model,
    pub sim_box: &'a SimBox<D>,
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub seed: u64,
}

/// The new velocities and spins of one block's particles, and its virial parts.
struct BlockUpdate<D: Dim> {
    indices: Vec<usize>,
    velocities: Vec<D::Vector>,
    spins: Vec<D::Spin>,
    dissipative: Tensor,
    random: Tensor,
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
/// described in the module docs; return the friction and noise virial
/// `Σ r_ij ⊗ J_ij / h` if `want_virial`.
pub(crate) fn sweep<D: Dim>(
    ctx: &SweepContext<'_, D>,
    p: &mut Particles<D>,
    s: Sweep,
    want_virial: bool,
) -> Option<Virial> {
    let SweepContext {
        model,
        sim_box,
        inv_mass,
        inv_inertia,
        seed,
    } = *ctx;
    let n = p.len();
    let grid = SweepGrid::new(&p.positions, sim_box, model.max_cutoff);
    let ncells = grid.counts[0] * grid.counts[1] * grid.counts[2];
    // Bin particles by cell (stable: index order within a cell).
    let cells: Vec<usize> = p.positions.iter().map(|&x| grid.index(grid.cell_of::<D>(x))).collect();
    let mut starts = vec![0usize; ncells + 1];
    for &c in &cells {
        starts[c + 1] += 1;
    }
    for c in 0..ncells {
        starts[c + 1] += starts[c];
    }
    let mut members = vec![0usize; n];
    let mut fill = starts.clone();
    for (i, &c) in cells.iter().enumerate() {
        members[fill[c]] = i;
        fill[c] += 1;
    }
    // Offsets within a block, and the ordered cell pairs (a, b) a block owns: those
    // whose per-axis minimum is the corner, i.e. not both offsets 1 on any axis.
    let offsets: Vec<[usize; 3]> = (0..1usize << D::D)
        .map(|m| {
            let mut o = [0; 3];
            for (k, ok) in o.iter_mut().enumerate().take(D::D) {
                *ok = (m >> k) & 1;
            }
            o
        })
        .collect();
    let mut owned: Vec<(usize, usize)> = vec![];
    for a in 0..offsets.len() {
        for b in a..offsets.len() {
            if a & b == 0 {
                owned.push((a, b));
            }
        }
    }
    let rng = Rng::new(seed, Stream::PairNoise);
    let kt = model.kt;
    let mut total = Virial::default();
    for color in 0..1usize << D::D {
        let bit = |k: usize| (color >> k) & 1;
        if (0..D::D).any(|k| grid.counts[k] == 1 && bit(k) == 1) {
            continue; // a single cell along k: only colour bit 0 exists there
        }
        let corners: Vec<[usize; 3]> = (0..ncells)
            .map(|c| {
                [
                    c % grid.counts[0],
                    (c / grid.counts[0]) % grid.counts[1],
                    c / (grid.counts[0] * grid.counts[1]),
                ]
            })
            .filter(|c| (0..D::D).all(|k| c[k] & 1 == bit(k)))
            .collect();
        let results: Vec<BlockUpdate<D>> = corners
            .par_iter()
            .map(|&corner| {
                let cells_of_block: Vec<Option<usize>> = offsets.iter().map(|&o| grid.shifted(corner, o)).collect();
                // Local copies of the block's particles: (cell slot) -> range.
                let mut idx = vec![];
                let mut ranges = vec![(0usize, 0usize); offsets.len()];
                for (slot, c) in cells_of_block.iter().enumerate() {
                    let lo = idx.len();
                    if let Some(c) = c {
                        // A cell can appear twice only if counts == 1, which `shifted`
                        // rules out, so the slots are distinct cells.
                        idx.extend_from_slice(&members[starts[*c]..starts[c + 1]]);
                    }
                    ranges[slot] = (lo, idx.len());
                }
                let mut v: Vec<D::Vector> = idx.iter().map(|&i| p.velocities[i]).collect();
                let mut w: Vec<D::Spin> = idx.iter().map(|&i| p.spins[i]).collect();
                let mut vir_d = [[0.0; 3]; 3];
                let mut vir_r = [[0.0; 3]; 3];
                for &(a, b) in &owned {
                    if cells_of_block[a].is_none() || cells_of_block[b].is_none() {
                        continue;
                    }
                    let (ra, rb) = (ranges[a], ranges[b]);
                    for la in ra.0..ra.1 {
                        let lb0 = if a == b { la + 1 } else { rb.0 };
                        for lb in lb0..rb.1 {
                            pair_update::<D>(
                                model,
                                sim_box,
                                p,
                                (idx[la], idx[lb]),
                                (la, lb),
                                &mut v,
                                &mut w,
                                inv_mass,
                                inv_inertia,
                                &rng,
                                &s,
                                kt,
                                want_virial,
                                (&mut vir_d, &mut vir_r),
                            );
                        }
                    }
                }
                BlockUpdate {
                    indices: idx,
                    velocities: v,
                    spins: w,
                    dissipative: vir_d,
                    random: vir_r,
                }
            })
            .collect();
        for u in results {
            for (k, &i) in u.indices.iter().enumerate() {
                p.velocities[i] = u.velocities[k];
                p.spins[i] = u.spins[k];
            }
            for a in 0..3 {
                for b in 0..3 {
                    total.dissipative[a][b] += u.dissipative[a][b];
                    total.random[a][b] += u.random[a][b];
                }
            }
        }
    }
    want_virial.then_some(total)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pair_update<D: Dim>(
    model: &Model,
    sim_box: &SimBox<D>,
    p: &Particles<D>,
    (gi, gj): (usize, usize),
    (li, lj): (usize, usize),
    v: &mut [D::Vector],
    w: &mut [D::Spin],
    inv_mass: &[f64],
    inv_inertia: &[f64],
    rng: &Rng,
    s: &Sweep,
    kt: f64,
    want_virial: bool,
    (vir_d, vir_r): (&mut Tensor, &mut Tensor),
) {
    // Orient the pair from the smaller tag to the larger: the noise belongs to it.
    let (gi, gj, li, lj) = if p.tags[gi] < p.tags[gj] {
        (gi, gj, li, lj)
    } else {
        (gj, gi, lj, li)
    };
    let (ti, tj) = (p.types[gi] as usize, p.types[gj] as usize);
    let pm = model.pair(ti, tj);
    if pm.frictionless {
        return;
    }
    let rij = sim_box.minimum_image(p.positions[gi] - p.positions[gj]);
    let r2 = rij.dot(rij);
    if r2 >= pm.cutoff * pm.cutoff || r2 == 0.0 {
        return;
    }
    let r = r2.sqrt();
    let e = rij * (1.0 / r);
    let (imi, imj) = (inv_mass[ti], inv_mass[tj]);
    let (iii, iij) = (inv_inertia[ti], inv_inertia[tj]);
    let mob_par = imi + imj;
    let mob_perp = mob_par + 0.25 * r2 * (iii + iij);
    let u = v[li] - v[lj] + D::cross_vs(rij * 0.5, w[li] + w[lj]);
    let ue = u.dot(e);
    let upar = e * ue;
    let uperp = u - upar;
    let xi = if kt > 0.0 {
        rng.pair_normals(s.step, s.stage, 0, p.tags[gi], p.tags[gj])
    } else {
        [0.0; 4]
    };
    let mut x = D::Vector::zero();
    for k in 0..D::D {
        x[k] = xi[k];
    }
    let xpar = x.dot(e);
    let xperp = x - e * xpar;
    // Parallel component.
    let fpar = pm.friction_par.value(r, pm.cutoff);
    let lam = fpar * mob_par * s.h;
    let decay = (-lam).exp();
    let amp = (kt * mob_par * (-(-2.0 * lam).exp_m1())).max(0.0).sqrt();
    let j_det_par = upar * ((decay - 1.0) / mob_par);
    let j_rand_par = e * (amp * xpar / mob_par);
    let (mut j_det, mut j_rand) = (j_det_par, j_rand_par);
    if !pm.central {
        let fperp = pm.friction_perp.value(r, pm.cutoff);
        let lam = fperp * mob_perp * s.h;
        let decay = (-lam).exp();
        let amp = (kt * mob_perp * (-(-2.0 * lam).exp_m1())).max(0.0).sqrt();
        j_det += uperp * ((decay - 1.0) / mob_perp);
        j_rand += xperp * (amp / mob_perp);
    }
    let j = j_det + j_rand;
    v[li] += j * imi;
    v[lj] -= j * imj;
    let torque = D::cross_vv(rij, j) * -0.5;
    w[li] += torque * iii;
    w[lj] += torque * iij;
    if want_virial {
        let inv_h = 1.0 / s.h;
        for a in 0..D::D {
            for b in 0..D::D {
                vir_d[a][b] += rij[a] * j_det[b] * inv_h;
                vir_r[a][b] += rij[a] * j_rand[b] * inv_h;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};
    use crate::model::{Conservative, Dissipation, ModelSpec, PairSpec, ParticleType, Weight};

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
            sweep(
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
        sweep(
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
        sweep(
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
