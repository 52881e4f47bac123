//! The force and torque of one pair: the formula, once (docs/model.md §2).
//!
//! ```text
//! u   = v_ij + (r_ij/2) × (ω_i + ω_j)
//! F^C = F(r) e                                  F(r) = -V'(r)
//! F^D = -f_par (u·e) e - f_perp (u - (u·e) e)   (translational + rotational friction)
//! F~  = sqrt(2 kT / dt) [ sqrt(f_par) ξ_par + sqrt(f_perp) ξ_perp ]       (projected)
//!     = sqrt(2 kT / dt) (ã ξ̄^S + b̃ (tr ξ / D) 1 + c̃ ξ^A) · e              (matrix)
//! N_i = N_j = -(r_ij × F_ij) / 2
//! ```
//!
//! Both noise forms have the covariance `2 kT f / dt` of the fluctuation–dissipation
//! theorem. The matrix form is the paper's literal construction (eq. sum3) with a D×D
//! matrix ξ of standard normals per pair and step; the projected form draws D normals.
//! In the projected form the normals belong to the pair oriented from the smaller tag
//! to the larger, so the sign `s = ±1` makes `F~_ji = -F~_ij` exactly; the matrix form
//! is antisymmetric through `e`. Every operation is exactly antisymmetric under
//! `i ↔ j` in floating point (negation is exact), so a pair computed from either side
//! gives forces that are bitwise negatives of each other.

use super::weight::power;
use super::PairModel;
use crate::math::{Dim, VectorOps};
use crate::rng::Rng;

/// How the pair noise is drawn; both have the same law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseForm {
    /// D normals per pair, projected on e and its complement (fast default).
    Projected,
    /// The paper's D×D Wiener matrix per pair (reference).
    Matrix,
}

/// The random numbers of one force evaluation: generator, counter and scale.
#[derive(Clone, Copy, Debug)]
pub struct NoiseSource {
    /// The keyed generator of the pair-noise stream.
    pub rng: Rng,
    /// The step counter of this evaluation.
    pub step: u64,
    /// The sub-stage within the step (integrators with several evaluations).
    pub stage: u8,
    /// `sqrt(2 kT / dt)`; zero switches the noise off.
    pub scale: f64,
    /// Projected or matrix.
    pub form: NoiseForm,
}

/// The force on particle i from j, split by origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairTerms<D: Dim> {
    /// `F^C`.
    pub conservative: D::Vector,
    /// `F^T + F^R`.
    pub dissipative: D::Vector,
    /// `F~`.
    pub random: D::Vector,
}

impl<D: Dim> PairTerms<D> {
    /// The total force `F_ij`.
    #[inline(always)]
    pub fn total(&self) -> D::Vector {
        self.conservative + self.dissipative + self.random
    }
}

/// The torque that the pair force `f` exerts on each of i and j: `-(r_ij × F_ij)/2`.
#[inline(always)]
pub fn pair_torque<D: Dim>(rij: D::Vector, f: D::Vector) -> D::Spin {
    D::cross_vv(rij, f) * -0.5
}

/// The radial functions of a pair at distance r: the conservative force F(r) and the
/// frictions f_par(r), f_perp(r) (zero for a central or frictionless pair). In closed
/// form for powers of 1 - r/r_c, with the same operations as their general form (the
/// same bits), else looked up.
#[inline(always)]
pub fn radial_functions(pm: &PairModel, r: f64) -> (f64, f64, f64) {
    let rc = pm.cutoff;
    match &pm.power_form {
        Some(k) => {
            let x = 1.0 - r / rc;
            let fperp = if pm.central {
                0.0
            } else {
                k.gamma_perp * power(x, k.s_perp)
            };
            (k.a * x, k.gamma_par * power(x, k.s_par), fperp)
        }
        None if pm.frictionless => (pm.conservative.force.value(r, rc), 0.0, 0.0),
        None => (
            pm.conservative.force.value(r, rc),
            pm.friction_par.value(r, rc),
            if pm.central { 0.0 } else { pm.friction_perp.value(r, rc) },
        ),
    }
}

/// The conservative force alone of j on i, `r_ij F(r)/r` (`r2 = |r_ij|²`): what the
/// pair loop computes when the integrator applies friction and noise itself.
#[inline(always)]
pub fn conservative_force<D: Dim>(pm: &PairModel, rij: D::Vector, r2: f64) -> D::Vector {
    let r = r2.sqrt();
    rij * (pm.conservative.force.value(r, pm.cutoff) / r)
}

/// The contact velocity `u = v_ij + (r_ij/2) × (ω_i + ω_j)` of a pair, from its
/// relative velocity and its spin sum `wsum`.
#[inline(always)]
pub fn contact_velocity<D: Dim>(vij: D::Vector, rij: D::Vector, wsum: D::Spin) -> D::Vector {
    vij + D::cross_vs(rij * 0.5, wsum)
}

/// The standard normals of one pair's projected noise at one stage of a step, keyed
/// by the unordered tag pair: for a central pair only the component along e, one
/// draw of its own; otherwise D normals `full` and their component along e.
#[derive(Clone, Copy, Debug)]
pub struct PairNormals<D: Dim> {
    /// `ξ · e` (for a central pair, ξ_e itself).
    pub along: f64,
    /// ξ (zero for a central pair).
    pub full: D::Vector,
}

impl<D: Dim> PairNormals<D> {
    /// The normals of the pair of tags `tags` at `(step, stage)`, for the unit vector
    /// `e` of the pair.
    #[inline(always)]
    pub fn draw(rng: Rng, (step, stage): (u64, u8), (tag_i, tag_j): (u32, u32), e: D::Vector, central: bool) -> Self {
        if central {
            return PairNormals {
                along: rng.pair_normal(step, stage, 0, tag_i, tag_j),
                full: D::Vector::zero(),
            };
        }
        let xi = rng.pair_normals(step, stage, 0, tag_i, tag_j);
        let mut full = D::Vector::zero();
        for k in 0..D::D {
            full[k] = xi[k];
        }
        PairNormals {
            along: full.dot(e),
            full,
        }
    }
}

/// The force of j on i for a pair at separation `rij` (`r2 = |rij|² < r_c²`, r > 0),
/// relative velocity `vij` and spin sum `wsum = ω_i + ω_j`.
///
/// ```
/// use fpmd_core::math::{Vect, D3};
/// use fpmd_core::model::*;
/// use fpmd_core::rng::{Rng, Stream};
/// let spec = PairSpec {
///     types: (0, 0),
///     cutoff: 1.0,
///     conservative: Conservative::Dpd { a: 25.0 },
///     dissipation: Dissipation::Friction {
///         gamma_par: 4.5, gamma_perp: 4.5,
///         weight_par: Weight::Power { s: 2.0 }, weight_perp: Weight::Power { s: 2.0 },
///     },
/// };
/// let pm = PairModel::new(&spec, 3, 0.0, 3.0, 1.0).unwrap();
/// let noise = NoiseSource {
///     rng: Rng::new(1, Stream::PairNoise), step: 0, stage: 0, scale: 0.0,
///     form: NoiseForm::Projected,
/// };
/// // Two particles 0.5 apart on x, approaching at unit speed, no spin:
/// let f = pair_force::<D3>(&pm, Vect([0.5, 0.0, 0.0]), 0.25, Vect([-1.0, 0.0, 0.0]),
///                          Vect([0.0; 3]), &noise, 0, 1);
/// assert_eq!(f.conservative, Vect([12.5, 0.0, 0.0]));     // a (1 - r)
/// assert_eq!(f.dissipative, Vect([1.125, 0.0, 0.0]));     // γ (1 - r)² (u·e)
/// ```
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn pair_force<D: Dim>(
    pm: &PairModel,
    rij: D::Vector,
    r2: f64,
    vij: D::Vector,
    wsum: D::Spin,
    noise: &NoiseSource,
    tag_i: u32,
    tag_j: u32,
) -> PairTerms<D> {
    let r = r2.sqrt();
    let e = rij * (1.0 / r);
    let (fc, fpar, fperp) = radial_functions(pm, r);
    let conservative = e * fc;
    if pm.frictionless {
        return PairTerms {
            conservative,
            dissipative: D::Vector::zero(),
            random: D::Vector::zero(),
        };
    }
    let u = if pm.central {
        vij
    } else {
        contact_velocity::<D>(vij, rij, wsum)
    };
    let ue = u.dot(e);
    let upar = e * ue;
    let dissipative = if pm.central {
        upar * -fpar
    } else {
        upar * -fpar - (u - upar) * fperp
    };
    let random = if noise.scale == 0.0 {
        D::Vector::zero()
    } else {
        match noise.form {
            NoiseForm::Projected => projected_noise::<D>(pm, e, (fpar, fperp), noise, tag_i, tag_j),
            NoiseForm::Matrix => matrix_noise::<D>(pm, r, e, noise, tag_i, tag_j),
        }
    };
    PairTerms {
        conservative,
        dissipative,
        random,
    }
}

#[inline(always)]
fn projected_noise<D: Dim>(
    pm: &PairModel,
    e: D::Vector,
    (friction_par, friction_perp): (f64, f64),
    noise: &NoiseSource,
    tag_i: u32,
    tag_j: u32,
) -> D::Vector {
    let apar = friction_par.max(0.0).sqrt();
    let x = PairNormals::<D>::draw(noise.rng, (noise.step, noise.stage), (tag_i, tag_j), e, pm.central);
    if pm.central {
        // e is antisymmetric in i and j and ξ·e is not, so F~ needs no tag sign.
        return e * (noise.scale * apar * x.along);
    }
    let sign = if tag_i < tag_j { noise.scale } else { -noise.scale };
    let xpar = e * x.along;
    let aperp = friction_perp.max(0.0).sqrt();
    (xpar * apar + (x.full - xpar) * aperp) * sign
}

fn matrix_noise<D: Dim>(
    pm: &PairModel,
    r: f64,
    e: D::Vector,
    noise: &NoiseSource,
    tag_i: u32,
    tag_j: u32,
) -> D::Vector {
    let rc = pm.cutoff;
    let d = D::D;
    // D×D standard normals, row-major, from ceil(D²/4) Philox blocks.
    let mut w = [[0.0f64; 3]; 3];
    for b in 0..(d * d).div_ceil(4) {
        let xi = noise.rng.pair_normals(noise.step, noise.stage, b as u8, tag_i, tag_j);
        for (k, x) in xi.iter().enumerate() {
            let idx = 4 * b + k;
            if idx < d * d {
                w[idx / d][idx % d] = *x;
            }
        }
    }
    let amp = |k: usize| pm.noise_squared[k].value(r, rc).max(0.0).sqrt();
    let (a, b, c) = (amp(0), amp(1), amp(2));
    let trace: f64 = (0..d).map(|k| w[k][k]).sum::<f64>() / d as f64;
    let mut f = D::Vector::zero();
    for mu in 0..d {
        let mut s = 0.0;
        for nu in 0..d {
            let sym = 0.5 * (w[mu][nu] + w[nu][mu]);
            let anti = 0.5 * (w[mu][nu] - w[nu][mu]);
            let delta = if mu == nu { 1.0 } else { 0.0 };
            let m = a * (sym - delta * trace) + b * trace * delta + c * anti;
            s += m * e[nu];
        }
        f[mu] = s;
    }
    f * noise.scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};
    use crate::model::{Conservative, Dissipation, PairSpec, Weight};
    use crate::rng::Stream;

    /// Both sides of a pair give bitwise opposite forces, noise included, for the
    /// central (one-normal) and the non-central (projected and matrix) noise.
    #[test]
    fn both_sides_give_opposite_forces() {
        for gamma_perp in [0.0, 3.0] {
            let spec = PairSpec {
                types: (0, 0),
                cutoff: 1.0,
                conservative: Conservative::Dpd { a: 25.0 },
                dissipation: Dissipation::Friction {
                    gamma_par: 4.5,
                    gamma_perp,
                    weight_par: Weight::Power { s: 2.0 },
                    weight_perp: Weight::Power { s: 2.0 },
                },
            };
            for form in [NoiseForm::Projected, NoiseForm::Matrix] {
                let pm = PairModel::new(&spec, 3, 1.0, 3.0, 1.0).unwrap();
                let noise = NoiseSource {
                    rng: Rng::new(3, Stream::PairNoise),
                    step: 12,
                    stage: 0,
                    scale: 7.0,
                    form,
                };
                let (r, v, w) = (Vect([0.31, -0.2, 0.45]), Vect([0.3, 1.1, -0.7]), Vect([0.2, -1.0, 0.4]));
                let a = pair_force::<D3>(&pm, r, r.norm2(), v, w, &noise, 4, 9);
                let b = pair_force::<D3>(&pm, -r, r.norm2(), -v, w, &noise, 9, 4);
                assert_eq!(a.random, -b.random, "γ_perp = {gamma_perp}, {form:?}");
                assert_eq!(a.total(), -b.total());
                assert_ne!(a.random, Vect([0.0; 3]));
                let pm2 = PairModel::new(&spec, 2, 1.0, 3.0, 1.0).unwrap();
                let (r, v, w) = (Vect([0.31, -0.2]), Vect([0.3, 1.1]), Vect([0.2]));
                let a = pair_force::<D2>(&pm2, r, r.norm2(), v, w, &noise, 4, 9);
                let b = pair_force::<D2>(&pm2, -r, r.norm2(), -v, w, &noise, 9, 4);
                assert_eq!(a.total(), -b.total(), "2D γ_perp = {gamma_perp}, {form:?}");
            }
        }
    }

    /// The closed form of power weights gives the general path's terms to the bit,
    /// for central and transverse friction, with and without a conservative force and
    /// noise, in 2D and 3D; a model with another weight goes without it.
    #[test]
    fn closed_power_form_is_the_general_form_to_the_bit() {
        let spec = |a: f64, s: f64, rc: f64, gamma_perp: f64| PairSpec {
            types: (0, 0),
            cutoff: rc,
            conservative: if a == 0.0 {
                Conservative::None
            } else {
                Conservative::Dpd { a }
            },
            dissipation: Dissipation::Friction {
                gamma_par: 4.5,
                gamma_perp,
                weight_par: Weight::Power { s },
                weight_perp: Weight::Power { s: 1.5 },
            },
        };
        let rng = Rng::new(8, Stream::InitialVelocities);
        let mut checked = 0;
        for (a, s, rc) in [
            (25.0, 2.0, 1.0),
            (0.0, 2.0, 1.0),
            (18.75, 1.0, 1.3),
            (25.0, 0.5, 0.9),
            (3.0, 0.37, 1.0),
        ] {
            for (gamma_perp, scale) in [(0.0, 0.0), (0.0, 7.0), (3.0, 0.0), (3.0, 7.0)] {
                let noise = NoiseSource {
                    rng: Rng::new(3, Stream::PairNoise),
                    step: 5,
                    stage: 1,
                    scale,
                    form: NoiseForm::Projected,
                };
                for d in [3usize, 2] {
                    let fast = PairModel::new(&spec(a, s, rc, gamma_perp), d, 1.0, 3.0, 1.0).unwrap();
                    assert!(fast.power_form.is_some(), "a = {a}, s = {s}");
                    let general = PairModel {
                        power_form: None,
                        ..fast.clone()
                    };
                    for k in 0..200u32 {
                        let u = rng.particle_uniforms(0, 0, 0, k);
                        let w = rng.particle_uniforms(0, 0, 1, k);
                        let r3 = Vect([u[0] - 0.5, u[1] - 0.5, u[2] - 0.5]) * (1.1 * rc);
                        let v3 = Vect([w[0] - 0.5, w[1] - 0.5, w[2] - 0.5]) * 4.0;
                        let terms = |t: PairTerms<D3>| (t.conservative, t.dissipative, t.random);
                        let terms2 = |t: PairTerms<D2>| (t.conservative, t.dissipative, t.random);
                        if d == 3 {
                            let (r2, spin) = (r3.norm2(), Vect([w[3], -w[2], 0.5 * w[1]]));
                            if r2 >= rc * rc || r2 == 0.0 {
                                continue;
                            }
                            let f = pair_force::<D3>(&fast, r3, r2, v3, spin, &noise, k, k + 1);
                            let g = pair_force::<D3>(&general, r3, r2, v3, spin, &noise, k, k + 1);
                            assert_eq!(
                                terms(f),
                                terms(g),
                                "3D a = {a}, s = {s}, γ_perp = {gamma_perp}, pair {k}"
                            );
                        } else {
                            let (r, v) = (Vect([r3[0], r3[1]]), Vect([v3[0], v3[1]]));
                            let r2 = r.norm2();
                            if r2 >= rc * rc || r2 == 0.0 {
                                continue;
                            }
                            let f = pair_force::<D2>(&fast, r, r2, v, Vect([w[3]]), &noise, k, k + 1);
                            let g = pair_force::<D2>(&general, r, r2, v, Vect([w[3]]), &noise, k, k + 1);
                            assert_eq!(
                                terms2(f),
                                terms2(g),
                                "2D a = {a}, s = {s}, γ_perp = {gamma_perp}, pair {k}"
                            );
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 4000, "{checked} pairs");
        let mut lucy = spec(25.0, 2.0, 1.0, 0.0);
        if let Dissipation::Friction { weight_par, .. } = &mut lucy.dissipation {
            *weight_par = Weight::Lucy;
        }
        assert!(PairModel::new(&lucy, 3, 1.0, 3.0, 1.0).unwrap().power_form.is_none());
    }
}
