//! The loop over pairs: forces, torques and (on request) the virial.
//!
//! Generic over the dimension and monomorphised, with the pair formula of
//! [`crate::model::pair_force`] inlined. Each pair is computed once, from the cell list
//! ([`crate::cells`]), and its force is added to i and subtracted from j (its torque
//! added to both), in the fixed block order of [`CellList::for_each_block`]; the
//! virial and the potential energy are summed per block and the blocks' sums added
//! exactly ([`crate::exact`]), so the result is bit-identical for any number of
//! threads and any split of the box between processes.

use crate::cells::{CellList, Partner, Pass, SharedMut, CHUNK};
use crate::domain::{Decomposition, Field, ShearRows};
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::model::{pair_force, pair_torque, Model, NoiseSource};
use crate::system::{Particles, SimBox};
use rayon::prelude::*;

/// A 3×3 tensor (the first D×D entries are used).
pub type Tensor = [[f64; 3]; 3];

/// The pair virial `Σ_pairs r_ij ⊗ F_ij`, split by force, and the potential energy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Virial {
    /// Conservative part.
    pub conservative: Tensor,
    /// Dissipative (friction) part.
    pub dissipative: Tensor,
    /// Random part.
    pub random: Tensor,
    /// `Σ_pairs V(r_ij)`.
    pub potential_energy: f64,
}

#[inline(always)]
pub(crate) fn outer_add<D: Dim>(t: &mut Tensor, r: D::Vector, f: D::Vector, w: f64) {
    for a in 0..D::D {
        for b in 0..D::D {
            t[a][b] += w * r[a] * f[b];
        }
    }
}

/// What one evaluation of the pair forces needs besides the particles.
pub struct ForceInput<'a, D: Dim> {
    /// The resolved model.
    pub model: &'a Model,
    /// The box.
    pub sim_box: &'a SimBox<D>,
    /// The cell list of the current (sorted) storage order.
    pub cells: &'a CellList,
    /// The velocities to use in the friction (predicted velocities in DPD-VV).
    pub velocities: &'a [D::Vector],
    /// The spins to use in the friction.
    pub spins: &'a [D::Spin],
    /// The random numbers.
    pub noise: NoiseSource,
    /// Only the conservative force (the pair-split integrator treats friction and
    /// noise separately); torques are then zero.
    pub conservative_only: bool,
}

/// Compute the force and torque on every particle into `forces` and `torques`;
/// return the virial if `want_virial`, and then also add each particle's share of the
/// pair virial, `½ Σ_j r_ij ⊗ F_ij`, to `stress` if given. The particles must be
/// stored in the order the cell list was built for.
pub fn compute_forces<D: Dim>(
    input: &ForceInput<'_, D>,
    particles: &Particles<D>,
    forces: &mut [D::Vector],
    torques: &mut [D::Spin],
    want_virial: bool,
    stress: Option<&mut [Tensor]>,
) -> Option<Virial> {
    compute_forces_exact(input, particles, forces, torques, want_virial, stress, None).map(|v| v.value())
}

/// [`compute_forces`] with the virial as an exact sum, on one process's part of the
/// system when `decomposition` is given: its blocks only, with the colour-by-colour
/// exchange of the forces, torques and stresses of the cells it shares.
pub(crate) fn compute_forces_exact<D: Dim>(
    input: &ForceInput<'_, D>,
    particles: &Particles<D>,
    forces: &mut [D::Vector],
    torques: &mut [D::Spin],
    want_virial: bool,
    stress: Option<&mut [Tensor]>,
    mut decomposition: Option<&mut Decomposition>,
) -> Option<ExactVirial> {
    let n = particles.len();
    assert_eq!(input.cells.len(), n, "cell list out of date");
    // The raw writes below rely on every array having a slot per particle.
    assert!(forces.len() == n && torques.len() == n && input.velocities.len() == n && input.spins.len() == n);
    assert!(stress.as_ref().is_none_or(|s| s.len() == n));
    forces
        .par_iter_mut()
        .with_min_len(CHUNK)
        .for_each(|f| *f = D::Vector::zero());
    torques
        .par_iter_mut()
        .with_min_len(CHUNK)
        .for_each(|t| *t = D::Spin::zero());
    let out = Outputs {
        forces: SharedMut::new(forces),
        torques: SharedMut::new(torques),
        stress: stress.filter(|_| want_virial).map(SharedMut::new),
    };
    let mut fields = vec![Field::Vector(out.forces), Field::Spin(out.torques)];
    if let Some(st) = out.stress {
        fields.push(Field::Tensor(st));
    }
    let mut parts = {
        // SAFETY: `for_each_block_hooked` calls the hook between colours only.
        let mut exchange = decomposition
            .as_deref_mut()
            .map(|d| unsafe { d.colour_hook::<D>(input.cells, &fields) });
        let hook = exchange.as_mut().map(|h| h as &mut dyn FnMut(usize, Pass));
        match (want_virial, input.conservative_only) {
            (false, false) => visit::<D, false, false>(input, particles, out, hook),
            (true, false) => visit::<D, true, false>(input, particles, out, hook),
            (false, true) => visit::<D, false, true>(input, particles, out, hook),
            (true, true) => visit::<D, true, true>(input, particles, out, hook),
        }
    };
    if let Some(d) = decomposition.filter(|_| input.cells.has_shear_rows()) {
        // The Lees–Edwards pass of a split system runs on rank 0 (`crate::domain`).
        let read = [
            Field::Vector(SharedMut::read_only(input.velocities)),
            Field::Spin(SharedMut::read_only(input.spins)),
        ];
        let p = particles;
        if let Some(v) = d.shear_rows_on_root::<D, ExactVirial>(
            input.cells,
            (&p.positions, &p.types, &p.tags),
            (input.sim_box, input.model.max_cutoff),
            (&read, &fields),
            |rows| match (want_virial, input.conservative_only) {
                (false, false) => shear_pass::<D, false, false>(input, rows),
                (true, false) => shear_pass::<D, true, false>(input, rows),
                (false, true) => shear_pass::<D, false, true>(input, rows),
                (true, true) => shear_pass::<D, true, true>(input, rows),
            },
        ) {
            parts.push(v);
        }
    }
    if !want_virial {
        return None;
    }
    let mut total = ExactVirial::default();
    for p in &parts {
        total.merge(p);
    }
    Some(total)
}

#[derive(Clone, Copy)]
struct Outputs<D: Dim> {
    forces: SharedMut<D::Vector>,
    torques: SharedMut<D::Spin>,
    stress: Option<SharedMut<Tensor>>,
}

/// Add half of `r ⊗ f` to the per-particle stress of i and of j.
///
/// # Safety
/// As for the force writes: no other thread touches i or j.
#[inline(always)]
unsafe fn share_stress<D: Dim>(
    stress: &SharedMut<Tensor>,
    i: usize,
    j: usize,
    r: D::Vector,
    f: D::Vector,
    weight: f64,
) {
    outer_add::<D>(stress.at(i), r, f, 0.5 * weight);
    outer_add::<D>(stress.at(j), r, f, 0.5 * weight);
}

fn visit<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    hook: Option<&mut dyn FnMut(usize, Pass)>,
) -> Vec<ExactVirial> {
    input.cells.for_each_block_hooked::<D, ExactVirial, _, _>(
        ExactVirial::default,
        |total, block| {
            let mut vir = Virial::default();
            for (cell, partners) in block.rows() {
                // SAFETY: a block writes only to the particles of its own cells
                // (`CellList::for_each_block`).
                unsafe { row::<D, VIRIAL, CONSERVATIVE>(input, p, out, cell, partners, &mut vir) };
            }
            if VIRIAL {
                total.add(&vir);
            }
        },
        hook,
    )
}

/// The Lees–Edwards rows of a split system on rank 0's copy of the boundary rows:
/// read `[velocities, spins]`, written `[forces, torques, stresses?]`.
fn shear_pass<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    rows: &mut ShearRows<D>,
) -> ExactVirial {
    let ShearRows {
        particles,
        cells,
        read,
        written,
    } = rows;
    let (vel, spin) = read.split_at_mut(1);
    let (f, rest) = written.split_at_mut(1);
    let (t, st) = rest.split_at_mut(1);
    let out = Outputs {
        forces: SharedMut::new(f[0].vectors()),
        torques: SharedMut::new(t[0].spins()),
        stress: st.first_mut().map(|s| SharedMut::new(s.tensors())),
    };
    let local = ForceInput {
        model: input.model,
        sim_box: input.sim_box,
        cells,
        velocities: vel[0].vectors(),
        spins: spin[0].spins(),
        noise: input.noise,
        conservative_only: input.conservative_only,
    };
    let mut total = ExactVirial::default();
    cells.for_each_shear_row::<D>(|block| {
        let mut vir = Virial::default();
        for (cell, partners) in block.rows() {
            // SAFETY: one thread, and the arrays have a slot per particle.
            unsafe { row::<D, VIRIAL, CONSERVATIVE>(&local, particles, out, cell, partners, &mut vir) };
        }
        if VIRIAL {
            total.add(&vir);
        }
    });
    total
}

/// Every pair between the particles of one cell and its partner cells in a block:
/// the pair terms, added to i and subtracted from j.
///
/// # Safety
/// The caller guarantees that no other thread touches these cells' particles.
#[inline(always)]
unsafe fn row<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    cell: (usize, usize),
    partners: &[Partner<D>],
    vir: &mut Virial,
) {
    // The minimum-image test out of the candidate loop (most boxes need none).
    if input.cells.needs_image() {
        row_in::<D, VIRIAL, CONSERVATIVE, true>(input, p, out, cell, partners, vir)
    } else {
        row_in::<D, VIRIAL, CONSERVATIVE, false>(input, p, out, cell, partners, vir)
    }
}

/// [`row`], with (`IMAGE`) or without the minimum image of each separation.
///
/// # Safety
/// As for [`row`].
#[inline(always)]
unsafe fn row_in<D: Dim, const VIRIAL: bool, const CONSERVATIVE: bool, const IMAGE: bool>(
    input: &ForceInput<'_, D>,
    p: &Particles<D>,
    out: Outputs<D>,
    (a0, a1): (usize, usize),
    partners: &[Partner<D>],
    vir: &mut Virial,
) {
    let (pos, vel, spin) = (&p.positions[..], input.velocities, input.spins);
    let (types, tags) = (&p.types[..], &p.tags[..]);
    // Most candidates lie beyond every cutoff: test against the largest first, and
    // look the pair model up only for the rest.
    let max_cutoff2 = input.model.max_cutoff * input.model.max_cutoff;
    for i in a0..a1 {
        let xi = pos[i];
        let vi = vel[i];
        let wi = spin[i];
        let ti = types[i] as usize;
        let tagi = tags[i];
        let mut fi = D::Vector::zero();
        let mut tqi = D::Spin::zero();
        for cp in partners {
            let (b0, b1) = cp.range;
            let first = if cp.same { i + 1 } else { b0 };
            let xs = xi - cp.shift;
            let vs = vi - cp.vshift;
            for (k, &xj) in pos[first..b1].iter().enumerate() {
                let mut rij = xs - xj;
                let mut vsi = vs;
                if IMAGE {
                    let (d, crossings) = input.sim_box.minimum_image_sheared(rij);
                    rij = d;
                    if crossings != 0 {
                        vsi[0] -= crossings as f64 * input.sim_box.shear_velocity();
                    }
                }
                let r2 = rij.dot(rij);
                if r2 >= max_cutoff2 || r2 == 0.0 {
                    continue;
                }
                let j = first + k;
                let pm = input.model.pair(ti, types[j] as usize);
                if r2 >= pm.cutoff * pm.cutoff {
                    continue;
                }
                if CONSERVATIVE {
                    let r = r2.sqrt();
                    let fc = rij * (pm.conservative.force.value(r, pm.cutoff) / r);
                    fi += fc;
                    *out.forces.at(j) -= fc;
                    if VIRIAL {
                        outer_add::<D>(&mut vir.conservative, rij, fc, 1.0);
                        vir.potential_energy += pm.potential(r);
                        if let Some(st) = &out.stress {
                            share_stress::<D>(st, i, j, rij, fc, 1.0);
                        }
                    }
                    continue;
                }
                let terms = pair_force::<D>(pm, rij, r2, vsi - vel[j], wi + spin[j], &input.noise, tagi, tags[j]);
                let ft = terms.total();
                fi += ft;
                *out.forces.at(j) -= ft;
                if !pm.central {
                    // Central pairs exert no torque: r_ij × F_ij = 0 (up to round-off).
                    let tq = pair_torque::<D>(rij, ft);
                    tqi += tq;
                    *out.torques.at(j) += tq;
                }
                if VIRIAL {
                    outer_add::<D>(&mut vir.conservative, rij, terms.conservative, 1.0);
                    outer_add::<D>(&mut vir.dissipative, rij, terms.dissipative, 1.0);
                    outer_add::<D>(&mut vir.random, rij, terms.random, 1.0);
                    vir.potential_energy += pm.potential(r2.sqrt());
                    if let Some(st) = &out.stress {
                        share_stress::<D>(st, i, j, rij, ft, 1.0);
                    }
                }
            }
        }
        *out.forces.at(i) += fi;
        *out.torques.at(i) += tqi;
    }
}
