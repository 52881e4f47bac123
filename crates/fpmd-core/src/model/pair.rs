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
//!
//! The terms are written once, over a lane type ([`crate::math::lane`]): `pair_terms`
//! with the radial functions of [`PowerForm`] (`PowerLanes`), the projected noise
//! (`projected_noise`) and the torque (`lane_pair_torque`) are the scalar pair loop's
//! ([`pair_force`], `f64`) and the four-pair AVX2 batch's (`crate::forces::batch`,
//! `F64x4`), which only loads and stores around them and draws its normals four pairs
//! at a time. The pair-split sweep (`crate::integrate`) takes its radial functions,
//! contact velocity, normals and torque from here too. The forms the batch sends to
//! the scalar path stay `f64`: the looked-up radial functions and the matrix noise.
//! So a new friction form or noise form is written here (its key in [`NoiseForm::ALL`]),
//! and a new weight in `weight.rs`.

use super::weight::power;
use super::{PairModel, PowerForm};
use crate::math::lane::{Lane, LaneVectorOps};
use crate::math::{Dim, VectorOps};
use crate::rng::Rng;
use crate::virial::{outer_add, Virial};

/// How the pair noise is drawn; both have the same law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseForm {
    /// D normals per pair, projected on e and its complement (fast default).
    Projected,
    /// The paper's D×D Wiener matrix per pair (reference).
    Matrix,
}

impl NoiseForm {
    /// Every form: its key in configurations (`integrator.noise`) and what it is.
    pub const ALL: [(NoiseForm, &'static str, &'static str); 2] = [
        (NoiseForm::Projected, "projected", "D normals per pair, default"),
        (NoiseForm::Matrix, "matrix", "the paper's D×D Wiener matrix"),
    ];

    /// The form of configuration key `key`.
    pub fn from_key(key: &str) -> Option<NoiseForm> {
        Self::ALL.iter().find(|(_, k, _)| *k == key).map(|(f, _, _)| *f)
    }

    /// Whether the pair-split integrator's exact update (`crate::integrate`) draws
    /// its noise in this form; it draws the projected form, of the same law.
    pub fn pair_split(self) -> bool {
        self == NoiseForm::Projected
    }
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

    /// Add the pair's virial `r_ij ⊗ F` to `vir`, term by term.
    #[inline(always)]
    pub(crate) fn add_virial(&self, rij: D::Vector, vir: &mut Virial) {
        outer_add::<D>(&mut vir.conservative, rij, self.conservative, 1.0);
        outer_add::<D>(&mut vir.dissipative, rij, self.dissipative, 1.0);
        outer_add::<D>(&mut vir.random, rij, self.random, 1.0);
    }
}

/// [`PairTerms`] over lanes: the terms of one pair (`f64`) or of four.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LaneTerms<D: Dim, L: Lane> {
    pub(crate) conservative: D::LaneVector<L>,
    pub(crate) dissipative: D::LaneVector<L>,
    pub(crate) random: D::LaneVector<L>,
}

impl<D: Dim, L: Lane> LaneTerms<D, L> {
    /// The total force `F_ij`, `(F^C + F^D) + F~`.
    #[inline(always)]
    pub(crate) fn total(&self) -> D::LaneVector<L> {
        self.conservative + self.dissipative + self.random
    }
}

/// What a pair model is: central (no perpendicular friction, no spin coupling) or
/// not, and frictionless (no friction, no noise) or not.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PairShape {
    pub(crate) central: bool,
    pub(crate) frictionless: bool,
}

/// What the terms of a pair (or of one pair per lane) depend on: the separation
/// `r_ij`, `r2 = |r_ij|²` (`0 < r2 < r_c²`), the relative velocity `v_ij` and the spin
/// sum `ω_i + ω_j`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PairState<D: Dim, L: Lane> {
    pub(crate) rij: D::LaneVector<L>,
    pub(crate) r2: L,
    pub(crate) vij: D::LaneVector<L>,
    pub(crate) wsum: D::LaneSpin<L>,
}

/// The terms of one pair, or of one pair per lane: the formula of the module
/// documentation, written once for the scalar pair loop ([`pair_force`], `L = f64`)
/// and for the four-pair batch (`crate::forces::batch`).
///
/// `radial` gives the radial functions and `noise` the random force.
#[inline(always)]
pub(crate) fn pair_terms<D: Dim, L: Lane>(
    shape: PairShape,
    PairState { rij, r2, vij, wsum }: PairState<D, L>,
    radial: impl RadialLanes<L>,
    noise: impl NoiseLanes<D, L>,
) -> LaneTerms<D, L> {
    let r = r2.sqrt();
    let e = rij * (L::splat(1.0) / r);
    let (fc, fpar, fperp) = radial.at(r);
    let conservative = e * fc;
    if shape.frictionless {
        let zero = <D::LaneVector<L> as LaneVectorOps<L>>::zero();
        return LaneTerms {
            conservative,
            dissipative: zero,
            random: zero,
        };
    }
    let u = if shape.central {
        vij
    } else {
        lane_contact_velocity::<D, L>(vij, rij, wsum)
    };
    let ue = u.dot(e);
    let upar = e * ue;
    let dissipative = if shape.central {
        upar * -fpar
    } else {
        upar * -fpar - (u - upar) * fperp
    };
    LaneTerms {
        conservative,
        dissipative,
        random: noise.force(r, e, (fpar, fperp)),
    }
}

/// The radial functions of the pair in each lane at distance `r`: `(F(r), f_par(r),
/// f_perp(r))`. (A trait, not a closure, so that its `#[inline(always)]` holds.)
pub(crate) trait RadialLanes<L: Lane> {
    /// `(F(r), f_par(r), f_perp(r))`.
    fn at(&self, r: L) -> (L, L, L);
}

/// The random force `F~` of the pair in each lane, from r, e and the frictions (zero
/// without noise).
pub(crate) trait NoiseLanes<D: Dim, L: Lane> {
    /// `F~`.
    fn force(&self, r: L, e: D::LaneVector<L>, frictions: (L, L)) -> D::LaneVector<L>;
}

/// The torque that the pair force `f` exerts on each of i and j: `-(r_ij × F_ij)/2`.
#[inline(always)]
pub fn pair_torque<D: Dim>(rij: D::Vector, f: D::Vector) -> D::Spin {
    D::spin_from_lanes(lane_pair_torque::<D, f64>(D::lanes(rij), D::lanes(f)))
}

/// [`pair_torque`] over lanes.
#[inline(always)]
pub(crate) fn lane_pair_torque<D: Dim, L: Lane>(rij: D::LaneVector<L>, f: D::LaneVector<L>) -> D::LaneSpin<L> {
    D::lane_cross_vv::<L>(rij, f) * L::splat(-0.5)
}

/// The radial functions of a pair at distance r: the conservative force F(r) and the
/// frictions f_par(r), f_perp(r) (zero for a central or frictionless pair). In closed
/// form for powers of 1 - r/r_c ([`PowerLanes`]), with the same operations as their
/// general form (the same bits), else looked up.
#[inline(always)]
pub fn radial_functions(pm: &PairModel, r: f64) -> (f64, f64, f64) {
    let rc = pm.cutoff;
    match &pm.power_form {
        Some(k) => PowerLanes::of(k, rc, pm.central).at(r),
        None if pm.frictionless => (pm.conservative.force.value(r, rc), 0.0, 0.0),
        None => (
            pm.conservative.force.value(r, rc),
            pm.friction_par.value(r, rc),
            if pm.central { 0.0 } else { pm.friction_perp.value(r, rc) },
        ),
    }
}

impl RadialLanes<f64> for &PairModel {
    #[inline(always)]
    fn at(&self, r: f64) -> (f64, f64, f64) {
        radial_functions(self, r)
    }
}

/// A [`PowerForm`] with its cutoff and coefficients in lanes (one pair model per lane)
/// and its exponents shared: `F(r) = a x`, `f_par = γ_par x^s_par`, `f_perp = γ_perp
/// x^s_perp` (zero when `central`), `x = 1 - r/r_c`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PowerLanes<L> {
    pub(crate) cutoff: L,
    pub(crate) a: L,
    pub(crate) gamma_par: L,
    pub(crate) gamma_perp: L,
    pub(crate) s_par: f64,
    pub(crate) s_perp: f64,
    pub(crate) central: bool,
}

impl PowerLanes<f64> {
    /// The form `k` with cutoff `cutoff` in one lane.
    #[inline(always)]
    pub(crate) fn of(k: &PowerForm, cutoff: f64, central: bool) -> Self {
        PowerLanes {
            cutoff,
            a: k.a,
            gamma_par: k.gamma_par,
            gamma_perp: k.gamma_perp,
            s_par: k.s_par,
            s_perp: k.s_perp,
            central,
        }
    }
}

impl<L: Lane> RadialLanes<L> for PowerLanes<L> {
    #[inline(always)]
    fn at(&self, r: L) -> (L, L, L) {
        let x = L::splat(1.0) - r / self.cutoff;
        let fperp = if self.central {
            L::splat(0.0)
        } else {
            self.gamma_perp * power(x, self.s_perp)
        };
        (self.a * x, self.gamma_par * power(x, self.s_par), fperp)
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
    D::from_lanes(lane_contact_velocity::<D, f64>(
        D::lanes(vij),
        D::lanes(rij),
        D::spin_lanes(wsum),
    ))
}

/// [`contact_velocity`] over lanes.
#[inline(always)]
pub(crate) fn lane_contact_velocity<D: Dim, L: Lane>(
    vij: D::LaneVector<L>,
    rij: D::LaneVector<L>,
    wsum: D::LaneSpin<L>,
) -> D::LaneVector<L> {
    vij + D::lane_cross_vs::<L>(rij * L::splat(0.5), wsum)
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
    /// `e` of the pair. (The four-pair batch draws the same numbers with
    /// `crate::rng::avx2`.)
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
            along: along::<D, f64>(D::lanes(full), D::lanes(e)),
            full,
        }
    }
}

/// The component `ξ · e` of a pair's normals along e.
#[inline(always)]
pub(crate) fn along<D: Dim, L: Lane>(full: D::LaneVector<L>, e: D::LaneVector<L>) -> L {
    full.dot(e)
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
    let shape = PairShape {
        central: pm.central,
        frictionless: pm.frictionless,
    };
    let state = PairState {
        rij: D::lanes(rij),
        r2,
        vij: D::lanes(vij),
        wsum: D::spin_lanes(wsum),
    };
    let t = pair_terms::<D, f64>(
        shape,
        state,
        pm,
        PairNoise {
            pm,
            noise,
            tags: (tag_i, tag_j),
        },
    );
    PairTerms {
        conservative: D::from_lanes(t.conservative),
        dissipative: D::from_lanes(t.dissipative),
        random: D::from_lanes(t.random),
    }
}

/// The noise of one pair in either form, drawn by the scalar generator.
struct PairNoise<'a> {
    pm: &'a PairModel,
    noise: &'a NoiseSource,
    tags: (u32, u32),
}

impl<D: Dim> NoiseLanes<D, f64> for PairNoise<'_> {
    #[inline(always)]
    fn force(&self, r: f64, e: D::LaneVector<f64>, frictions: (f64, f64)) -> D::LaneVector<f64> {
        let (pm, noise, (tag_i, tag_j)) = (self.pm, self.noise, self.tags);
        if noise.scale == 0.0 {
            return <D::LaneVector<f64> as LaneVectorOps<f64>>::zero();
        }
        match noise.form {
            NoiseForm::Projected => {
                let when = (noise.step, noise.stage);
                let x = PairNormals::<D>::draw(noise.rng, when, self.tags, D::from_lanes(e), pm.central);
                let normals = (x.along, D::lanes(x.full));
                projected_noise::<D, f64>(e, frictions, normals, (noise.scale, tag_i < tag_j), pm.central)
            }
            NoiseForm::Matrix => D::lanes(matrix_noise::<D>(pm, r, D::from_lanes(e), noise, tag_i, tag_j)),
        }
    }
}

/// The projected noise `F~ = s [sqrt(f_par) ξ_par + sqrt(f_perp) ξ_perp]` of the
/// pair's normals (`ξ · e`, ξ), over lanes, with `s = scale = sqrt(2 kT / dt)` where
/// `oriented` (tag_i < tag_j: the normals belong to the pair oriented so), else
/// `-scale`. A central pair's needs no sign: e is antisymmetric in i and j, and its
/// own ξ_e is not.
#[inline(always)]
pub(crate) fn projected_noise<D: Dim, L: Lane>(
    e: D::LaneVector<L>,
    (friction_par, friction_perp): (L, L),
    (along, full): (L, D::LaneVector<L>),
    (scale, oriented): (L, L::Mask),
    central: bool,
) -> D::LaneVector<L> {
    let zero = L::splat(0.0);
    let apar = friction_par.max(zero).sqrt();
    if central {
        return e * (scale * apar * along);
    }
    let sign = L::select(oriented, scale, -scale);
    let xpar = e * along;
    let aperp = friction_perp.max(zero).sqrt();
    (xpar * apar + (full - xpar) * aperp) * sign
}

/// The matrix noise (one pair, `f64` only: its amplitudes are general radial
/// functions, and the batch sends this form to the scalar path).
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

    /// The pair terms in four lanes are those of `pair_force` lane by lane, to the
    /// bit: central and transverse friction, exponents the batch takes and one it
    /// does not (`powf`), with and without noise, pair models differing per lane.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn four_lanes_give_pair_force_to_the_bit() {
        use crate::math::lane::{F64x4, Lane, LaneVect};
        use std::arch::x86_64::*;
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        // The projected noise of four pairs, their normals drawn one pair at a time.
        struct Drawn {
            noise: NoiseSource,
            tags: [(u32, u32); 4],
            central: bool,
        }
        impl NoiseLanes<D3, F64x4> for Drawn {
            fn force(&self, _: F64x4, e: LaneVect<F64x4, 3>, frictions: (F64x4, F64x4)) -> LaneVect<F64x4, 3> {
                let (noise, tags, central) = (self.noise, self.tags, self.central);
                if noise.scale == 0.0 {
                    return LaneVect::zero();
                }
                let four = |x: [f64; 4]| F64x4(unsafe { _mm256_loadu_pd(x.as_ptr()) });
                let lanes = |x: F64x4| unsafe { std::mem::transmute::<__m256d, [f64; 4]>(x.0) };
                let e_of = |l: usize| Vect(std::array::from_fn(|c| lanes(e[c])[l]));
                let x: [PairNormals<D3>; 4] = std::array::from_fn(|l| {
                    PairNormals::draw(noise.rng, (noise.step, noise.stage), tags[l], e_of(l), central)
                });
                let full = LaneVect(std::array::from_fn(|c| four(std::array::from_fn(|l| x[l].full[c]))));
                let along = if central {
                    four(std::array::from_fn(|l| x[l].along))
                } else {
                    super::along::<D3, F64x4>(full, e)
                };
                let below = tags.map(|(i, j)| -((i < j) as i64));
                let oriented =
                    unsafe { _mm256_castsi256_pd(_mm256_setr_epi64x(below[0], below[1], below[2], below[3])) };
                let scale = F64x4::splat(noise.scale);
                projected_noise::<D3, F64x4>(e, frictions, (along, full), (scale, oriented), central)
            }
        }
        let spec = |a: f64, s: f64, rc: f64, gamma_perp: f64| PairSpec {
            types: (0, 0),
            cutoff: rc,
            conservative: Conservative::Dpd { a },
            dissipation: Dissipation::Friction {
                gamma_par: 4.5,
                gamma_perp,
                weight_par: Weight::Power { s },
                weight_perp: Weight::Power { s: 0.5 },
            },
        };
        let four = |x: [f64; 4]| F64x4(unsafe { _mm256_loadu_pd(x.as_ptr()) });
        let lanes = |x: F64x4| unsafe { std::mem::transmute::<__m256d, [f64; 4]>(x.0) };
        let draw = Rng::new(8, Stream::InitialVelocities);
        let mut checked = 0;
        for s in [2.0, 0.25, 0.37] {
            for gamma_perp in [0.0, 3.0] {
                for scale in [0.0, 7.0] {
                    let noise = NoiseSource {
                        rng: Rng::new(3, Stream::PairNoise),
                        step: 5,
                        stage: 1,
                        scale,
                        form: NoiseForm::Projected,
                    };
                    let pms: Vec<PairModel> = [(25.0, 1.0), (18.0, 1.2), (30.0, 0.9), (25.0, 1.1)]
                        .iter()
                        .map(|&(a, rc)| PairModel::new(&spec(a, s, rc, gamma_perp), 3, 1.0, 3.0, 1.0).unwrap())
                        .collect();
                    let central = pms[0].central;
                    for k in 0..100u32 {
                        let u = |l: usize, c: u8| draw.particle_uniforms(k as u64, c, 0, l as u32);
                        let pair = |l: usize| {
                            let (x, v, w) = (u(l, 0), u(l, 1), u(l, 2));
                            let r = Vect([x[0] - 0.5, x[1] - 0.5, x[2] - 0.5]) * (1.1 * pms[l].cutoff);
                            (
                                r,
                                Vect([v[0] - 0.5, v[1], -v[2]]) * 3.0,
                                Vect([w[0], -w[1], w[2] - 0.5]),
                            )
                        };
                        let pairs: [_; 4] = std::array::from_fn(pair);
                        let inside = |l: usize| {
                            let r2 = pairs[l].0.norm2();
                            r2 < pms[l].cutoff * pms[l].cutoff && r2 > 0.0
                        };
                        if !(0..4).all(inside) {
                            continue;
                        }
                        let tags: [(u32, u32); 4] = [(k, k + 1), (k + 9, k), (2 * k, 2 * k + 3), (k + 5, 1)];
                        let want: [PairTerms<D3>; 4] = std::array::from_fn(|l| {
                            let (r, v, w) = pairs[l];
                            pair_force::<D3>(&pms[l], r, r.norm2(), v, w, &noise, tags[l].0, tags[l].1)
                        });
                        let column = |f: &dyn Fn(usize) -> Vect<3>| {
                            LaneVect(std::array::from_fn(|c| four(std::array::from_fn(|l| f(l)[c]))))
                        };
                        let param =
                            |f: fn(&PowerForm) -> f64| four(std::array::from_fn(|l| f(&pms[l].power_form.unwrap())));
                        let form = PowerLanes {
                            cutoff: four(std::array::from_fn(|l| pms[l].cutoff)),
                            a: param(|k| k.a),
                            gamma_par: param(|k| k.gamma_par),
                            gamma_perp: param(|k| k.gamma_perp),
                            s_par: s,
                            s_perp: if central { 0.0 } else { 0.5 },
                            central,
                        };
                        let rij = column(&|l| pairs[l].0);
                        let state = PairState {
                            rij,
                            r2: four(std::array::from_fn(|l| pairs[l].0.norm2())),
                            vij: column(&|l| pairs[l].1),
                            wsum: column(&|l| pairs[l].2),
                        };
                        let shape = PairShape {
                            central,
                            frictionless: false,
                        };
                        let noise = Drawn { noise, tags, central };
                        let got = pair_terms::<D3, F64x4>(shape, state, form, noise);
                        let torque = lane_pair_torque::<D3, F64x4>(rij, got.total());
                        for l in 0..4 {
                            let at = |v: LaneVect<F64x4, 3>| std::array::from_fn(|c| lanes(v[c])[l].to_bits());
                            let bits = |v: Vect<3>| v.0.map(f64::to_bits);
                            let case = format!("s = {s}, γ_perp = {gamma_perp}, scale = {scale}, pair {k}, lane {l}");
                            assert_eq!(at(got.conservative), bits(want[l].conservative), "{case}");
                            assert_eq!(at(got.dissipative), bits(want[l].dissipative), "{case}");
                            assert_eq!(at(got.random), bits(want[l].random), "{case}");
                            let tq = pair_torque::<D3>(pairs[l].0, want[l].total());
                            assert_eq!(at(torque), bits(tq), "{case}");
                        }
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 100, "{checked} groups of four");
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
