//! The pair model: what a user states, and what it resolves to.
//!
//! docs/model.md §2 writes the pair force of the fluid particle model as
//!
//! ```text
//! F_ij = -V'(r) e  -  f_par(r) (u·e) e  -  f_perp(r) (u - (u·e) e)  +  F~_ij
//! u_ij = v_ij + (r_ij/2) × (ω_i + ω_j),        N_ij = -(r_ij × F_ij)/2
//! ```
//!
//! where `f_par = γ m T_par`, `f_perp = γ m T_perp` are frictions (force per velocity)
//! and the noise has covariance `2 k_B T f / dt` (fluctuation–dissipation). A user
//! states a model in one of three ways (docs/model.md §4), each resolved here to the same
//! triple `(V, f_par, f_perp)`:
//!
//! 1. friction form ([`Dissipation::Friction`]): `f_par = γ_par w_par(r)`,
//!    `f_perp = γ_perp w_perp(r)` (LAMMPS `dpd/ext` style);
//! 2. noise-amplitude form ([`Dissipation::NoiseAmplitudes`], Español 1997 eq. AB):
//!    `σ`, `Ã(r)`, `B̃(r)`, `C̃(r)`, with `γ = σ² m / (2 k_B T)` and
//!    `T_par = Ã²(1 - 1/D) + B̃²/D`, `T_perp = (Ã² + C̃²)/2`;
//! 3. smoothed-particle form ([`Dissipation::Smoothed`], eq. corres, Takeda et al.):
//!    a kernel W, viscosities η, ζ, number density n0:
//!    `γ m A = [η W'' + (2η + μ) W'/r] / (m n0²)`, `γ m B = μ (W'' - W'/r) / (m n0²)`
//!    with `μ = ζ + η (1 - 2/D)` (the paper's `ζ + η/3` in 3D), so that
//!    `f_perp = γ m A` and `f_par = γ m (A + B) = [(η + μ) W'' + 2η W'/r] / (m n0²)`.
//!
//! The paper has identical particles; with two types of unequal mass the mass `m` in
//! forms 2 and 3 is the mean of the two types' masses, and `fpmd check` says so.
//!
//! For thermal noise the frictions must be non-negative at every r (T positive
//! semi-definite). The smoothed-particle form with a bell-shaped kernel violates this
//! (the paper's point): [`Model::new`] finds the range of r where it fails and refuses
//! `k_B T > 0` with a message naming that range, while `k_B T = 0` runs.

mod pair;
mod weight;

pub(crate) use pair::{
    along, lane_pair_torque, pair_terms, projected_noise, NoiseLanes, PairShape, PairState, PowerLanes,
};
pub use pair::{
    conservative_force, contact_velocity, pair_force, pair_torque, radial_functions, NoiseForm, NoiseSource,
    PairNormals, PairTerms,
};
pub(crate) use weight::CLOSED_EXPONENTS;
pub use weight::{Kernel, Weight, WeightFunction};

use serde::Serialize;

/// One shape term of a radial function.
#[derive(Clone, Debug)]
enum Shape {
    /// `w(r)`.
    Weight(Weight),
    /// `w(r)²`.
    WeightSquared(Weight),
    /// `w'(r)`.
    Derivative(Weight),
    /// `w''(r)`.
    SecondDerivative(Weight),
    /// `w'(r)/r`.
    DerivativeOverR(Weight),
}

/// A radial function `Σ coef_k shape_k(r)` on `[0, cutoff]`: a friction, a squared
/// noise amplitude or a conservative force.
#[derive(Clone, Debug)]
pub struct Radial {
    terms: Vec<(f64, Shape)>,
}

impl Radial {
    /// The function that is zero everywhere.
    pub fn zero() -> Self {
        Radial { terms: vec![] }
    }

    /// `coef · w(r)`.
    pub fn scaled(coef: f64, weight: Weight) -> Self {
        if coef == 0.0 {
            return Self::zero();
        }
        Radial {
            terms: vec![(coef, Shape::Weight(weight))],
        }
    }

    fn from_terms(terms: Vec<(f64, Shape)>) -> Self {
        Radial {
            terms: terms.into_iter().filter(|(c, _)| *c != 0.0).collect(),
        }
    }

    fn sum(a: &Radial, ca: f64, b: &Radial, cb: f64) -> Radial {
        let mut terms: Vec<(f64, Shape)> = a.terms.iter().map(|(c, s)| (c * ca, s.clone())).collect();
        terms.extend(b.terms.iter().map(|(c, s)| (c * cb, s.clone())));
        Radial::from_terms(terms)
    }

    /// Whether the function is identically zero.
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    /// `(c, s)` if the function is `c (1 - r/r_c)^s` (zero: `c = 0`, `s = 1`).
    fn as_power(&self) -> Option<(f64, f64)> {
        match self.terms.as_slice() {
            [] => Some((0.0, 1.0)),
            [(c, Shape::Weight(Weight::Power { s }))] => Some((*c, *s)),
            _ => None,
        }
    }

    /// The value at `r ≤ cutoff`.
    #[inline(always)]
    pub fn value(&self, r: f64, cutoff: f64) -> f64 {
        match self.terms.as_slice() {
            [] => 0.0,
            [(c, Shape::Weight(w))] => c * w.value(r, cutoff),
            terms => terms.iter().map(|(c, s)| c * shape_value(s, r, cutoff)).sum(),
        }
    }
}

fn shape_value(s: &Shape, r: f64, cutoff: f64) -> f64 {
    match s {
        Shape::Weight(w) => w.value(r, cutoff),
        Shape::WeightSquared(w) => {
            let x = w.value(r, cutoff);
            x * x
        }
        Shape::Derivative(w) => w.derivative(r, cutoff),
        Shape::SecondDerivative(w) => w.second_derivative(r, cutoff),
        Shape::DerivativeOverR(w) => w.derivative_over_r(r, cutoff),
    }
}

/// The conservative interaction of a pair of types, as stated by the user.
#[derive(Clone, Debug)]
pub enum Conservative {
    /// No conservative force.
    None,
    /// Groot–Warren soft repulsion: `F = a (1 - r/r_c)`, `V = a r_c (1 - r/r_c)²/2`.
    Dpd {
        /// The repulsion parameter a (force).
        a: f64,
    },
    /// Smoothed-particle pressure (eq. corres): `V = 2 p0 W(r) / (m n0²)`.
    Smoothed {
        /// The pressure p0.
        pressure: f64,
        /// The kernel shape (support = the cutoff).
        kernel: Weight,
        /// The number density n0; `None` takes the system's.
        number_density: Option<f64>,
    },
}

/// One noise amplitude of the noise-amplitude form: `amplitude · w(r)`.
#[derive(Clone, Debug)]
pub struct Amplitude {
    /// The dimensionless prefactor.
    pub amplitude: f64,
    /// The range.
    pub weight: Weight,
}

/// The friction and noise of a pair of types, in one of the three ways of docs/model.md §4.
#[derive(Clone, Debug)]
pub enum Dissipation {
    /// No friction and no noise.
    None,
    /// Friction form: `f_par = γ_par w_par(r)`, `f_perp = γ_perp w_perp(r)`.
    Friction {
        /// γ_par (force per velocity).
        gamma_par: f64,
        /// γ_perp (force per velocity).
        gamma_perp: f64,
        /// w_par.
        weight_par: Weight,
        /// w_perp.
        weight_perp: Weight,
    },
    /// The paper's noise-amplitude form: `σ`, `Ã`, `B̃`, `C̃` (eq. sum3, AB).
    NoiseAmplitudes {
        /// σ, the overall noise amplitude.
        sigma: f64,
        /// Ã: the traceless symmetric part.
        a_tilde: Amplitude,
        /// B̃: the trace part.
        b_tilde: Amplitude,
        /// C̃: the antisymmetric part.
        c_tilde: Amplitude,
    },
    /// Smoothed-particle form (eq. corres): viscosities on a kernel.
    Smoothed {
        /// Shear viscosity η.
        eta: f64,
        /// Bulk viscosity ζ.
        zeta: f64,
        /// Kernel shape (support = the cutoff).
        kernel: Weight,
        /// The number density n0; `None` takes the system's.
        number_density: Option<f64>,
    },
}

impl Dissipation {
    /// The name of the form, as written in configurations.
    pub fn form_name(&self) -> &'static str {
        match self {
            Dissipation::None => "none",
            Dissipation::Friction { .. } => "friction",
            Dissipation::NoiseAmplitudes { .. } => "noise",
            Dissipation::Smoothed { .. } => "smoothed",
        }
    }
}

/// A particle type.
#[derive(Clone, Debug)]
pub struct ParticleType {
    /// The name used in configurations and trajectories.
    pub name: String,
    /// Mass m.
    pub mass: f64,
    /// Moment of inertia I; `None` freezes the spin of this type (ω stays zero).
    pub inertia: Option<f64>,
}

/// The interaction between two types, as stated.
#[derive(Clone, Debug)]
pub struct PairSpec {
    /// Indices of the two types.
    pub types: (usize, usize),
    /// The cutoff r_c: every term vanishes beyond it.
    pub cutoff: f64,
    /// The conservative force.
    pub conservative: Conservative,
    /// Friction and noise.
    pub dissipation: Dissipation,
}

/// Everything that defines the physics of a system, as stated by the user.
#[derive(Clone, Debug)]
pub struct ModelSpec {
    /// Dimension D (2 or 3).
    pub dimension: usize,
    /// The thermal energy k_B T (0: no noise).
    pub kt: f64,
    /// The system's number density (the default n0 of the smoothed-particle form).
    pub number_density: f64,
    /// The particle types.
    pub types: Vec<ParticleType>,
    /// One entry for every unordered pair of types.
    pub pairs: Vec<PairSpec>,
}

/// What went wrong resolving a model: a message for the user.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelError(pub String);

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ModelError {}

/// The conservative force magnitude `F(r) = -V'(r)` and potential, resolved.
#[derive(Clone, Debug)]
pub struct ConservativeForce {
    /// `F(r) = -V'(r)` (positive: repulsive).
    pub force: Radial,
    /// `V(r)`.
    pub potential: Radial,
}

/// The resolved interaction of one pair of types.
#[derive(Clone, Debug)]
pub struct PairModel {
    /// The cutoff r_c.
    pub cutoff: f64,
    /// `F(r) = -V'(r)` and `V(r)`.
    pub conservative: ConservativeForce,
    /// `f_par(r) = γ m T_par(r)` (force per velocity).
    pub friction_par: Radial,
    /// `f_perp(r) = γ m T_perp(r)`.
    pub friction_perp: Radial,
    /// `(ã², b̃², c̃²)(r)`, the squared amplitudes of the literal D×D noise, scaled so
    /// that the noise is `sqrt(2 k_B T / dt) (ã ξ̄^S + b̃ tr ξ/D + c̃ ξ^A)·e`.
    pub noise_squared: [Radial; 3],
    /// The form the user stated ("friction", "noise", "smoothed", "none").
    pub form: &'static str,
    /// The mass m used by the noise-amplitude and smoothed-particle forms.
    pub mass: f64,
    /// Whether the friction is identically zero (no pair noise either).
    pub frictionless: bool,
    /// Whether `f_perp` is identically zero (standard DPD: spins decouple).
    pub central: bool,
    /// The radial functions in closed form, when all are powers of `1 - r/r_c` (the
    /// pair loop's fast path; DPD and transverse DPD have it).
    pub power_form: Option<PowerForm>,
}

/// `F(r) = a x`, `f_par(r) = γ_par x^s_par` and `f_perp(r) = γ_perp x^s_perp` with
/// `x = 1 - r/r_c`: DPD, transverse DPD and their generalised weights.
/// [`pair_force`] evaluates them in closed form with the same operations in the same
/// order as the general form (`c w(r)`, `w = x^s`), so the result is the same to the
/// bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerForm {
    /// The repulsion `a` (zero without a conservative force).
    pub a: f64,
    /// `γ_par` (zero without).
    pub gamma_par: f64,
    /// The exponent of the parallel friction weight.
    pub s_par: f64,
    /// `γ_perp` (zero without).
    pub gamma_perp: f64,
    /// The exponent of the perpendicular friction weight.
    pub s_perp: f64,
}

impl PairModel {
    /// Resolve one pair of types (`mass`: the mean mass of the two types).
    pub fn new(spec: &PairSpec, dimension: usize, kt: f64, number_density: f64, mass: f64) -> Result<Self, ModelError> {
        let rc = spec.cutoff;
        let d = dimension as f64;
        let n0_of = |n: Option<f64>| n.unwrap_or(number_density);
        let conservative = match &spec.conservative {
            Conservative::None => ConservativeForce {
                force: Radial::zero(),
                potential: Radial::zero(),
            },
            Conservative::Dpd { a } => ConservativeForce {
                force: Radial::scaled(*a, Weight::Power { s: 1.0 }),
                potential: Radial::scaled(a * rc / 2.0, Weight::Power { s: 2.0 }),
            },
            Conservative::Smoothed {
                pressure,
                kernel,
                number_density,
            } => {
                let n0 = n0_of(*number_density);
                let k = Kernel::new(kernel.clone(), rc, dimension);
                let c = 2.0 * pressure * k.norm / (mass * n0 * n0);
                ConservativeForce {
                    force: Radial::from_terms(vec![(-c, Shape::Derivative(kernel.clone()))]),
                    potential: Radial::scaled(c, kernel.clone()),
                }
            }
        };
        let (friction_par, friction_perp, noise_squared) = match &spec.dissipation {
            Dissipation::None => (
                Radial::zero(),
                Radial::zero(),
                [Radial::zero(), Radial::zero(), Radial::zero()],
            ),
            Dissipation::Friction {
                gamma_par,
                gamma_perp,
                weight_par,
                weight_perp,
            } => {
                let fpar = Radial::scaled(*gamma_par, weight_par.clone());
                let fperp = Radial::scaled(*gamma_perp, weight_perp.clone());
                let noise = friction_form_noise(&fpar, &fperp, d);
                (fpar, fperp, noise)
            }
            Dissipation::NoiseAmplitudes {
                sigma,
                a_tilde,
                b_tilde,
                c_tilde,
            } => {
                if kt <= 0.0 {
                    return Err(ModelError(
                        "the noise-amplitude form (dissipation.kind = \"noise\") needs kT > 0: \
                         its friction is γ = σ² m / (2 kT); state a noise-free model with \
                         kind = \"friction\" or kind = \"smoothed\" instead"
                            .into(),
                    ));
                }
                let k = sigma * sigma * mass * mass / (2.0 * kt);
                let sq = |a: &Amplitude| {
                    Radial::from_terms(vec![(
                        k * a.amplitude * a.amplitude,
                        Shape::WeightSquared(a.weight.clone()),
                    )])
                };
                let (a2, b2, c2) = (sq(a_tilde), sq(b_tilde), sq(c_tilde));
                let fpar = Radial::sum(&a2, 1.0 - 1.0 / d, &b2, 1.0 / d);
                let fperp = Radial::sum(&a2, 0.5, &c2, 0.5);
                (fpar, fperp, [a2, b2, c2])
            }
            Dissipation::Smoothed {
                eta,
                zeta,
                kernel,
                number_density,
            } => {
                let n0 = n0_of(*number_density);
                let k = Kernel::new(kernel.clone(), rc, dimension);
                let c = k.norm / (mass * n0 * n0);
                let mu = zeta + eta * (1.0 - 2.0 / d);
                let w2 = Shape::SecondDerivative(kernel.clone());
                let w1 = Shape::DerivativeOverR(kernel.clone());
                let fperp = Radial::from_terms(vec![(c * eta, w2.clone()), (c * (2.0 * eta + mu), w1.clone())]);
                let fpar = Radial::from_terms(vec![(c * (eta + mu), w2), (c * 2.0 * eta, w1)]);
                let noise = friction_form_noise(&fpar, &fperp, d);
                (fpar, fperp, noise)
            }
        };
        let frictionless = friction_par.is_zero() && friction_perp.is_zero();
        let central = friction_perp.is_zero();
        let power_form = match (
            conservative.force.as_power(),
            friction_par.as_power(),
            friction_perp.as_power(),
        ) {
            // `a x^1` only: the closed form writes the force as `a x`.
            (Some((a, 1.0)), Some((gamma_par, s_par)), Some((gamma_perp, s_perp))) => Some(PowerForm {
                a,
                gamma_par,
                s_par,
                gamma_perp,
                s_perp,
            }),
            _ => None,
        };
        let pm = PairModel {
            cutoff: rc,
            conservative,
            friction_par,
            friction_perp,
            noise_squared,
            form: spec.dissipation.form_name(),
            mass,
            frictionless,
            central,
            power_form,
        };
        if kt > 0.0 {
            pm.check_noise_consistency()?;
        }
        Ok(pm)
    }

    /// Ranges of r in (0, r_c) where `f_par` or `f_perp` is negative, so that no
    /// consistent thermal noise exists; empty when the noise is consistent.
    pub fn negative_friction_ranges(&self) -> Vec<(&'static str, f64, f64)> {
        let mut out = vec![];
        for (name, f) in [("T_par", &self.friction_par), ("T_perp", &self.friction_perp)] {
            for (a, b) in negative_ranges(|r| f.value(r, self.cutoff), self.cutoff) {
                out.push((name, a, b));
            }
        }
        out
    }

    fn check_noise_consistency(&self) -> Result<(), ModelError> {
        let bad = self.negative_friction_ranges();
        if bad.is_empty() {
            return Ok(());
        }
        let rc = self.cutoff;
        let list: Vec<String> = bad
            .iter()
            .map(|(n, a, b)| {
                format!(
                    "{n}(r) < 0 for {:.3} < r < {:.3} (= {:.3} to {:.3} times the cutoff)",
                    a,
                    b,
                    a / rc,
                    b / rc
                )
            })
            .collect();
        Err(ModelError(format!(
            "thermal noise is inconsistent with this {} model: {}; the friction matrix T(r) must be \
             positive semi-definite for the fluctuation-dissipation theorem (Espanol 1997). Run it \
             without noise (kT = 0), or choose a weight whose frictions are non-negative",
            self.form,
            list.join("; ")
        )))
    }

    /// `V(r)`.
    pub fn potential(&self, r: f64) -> f64 {
        if r >= self.cutoff {
            0.0
        } else {
            self.conservative.potential.value(r, self.cutoff)
        }
    }
}

/// The noise amplitudes of the friction form: `Ã = 0`, `B̃² = D T_par`, `C̃² = 2 T_perp`
/// (docs/model.md §4), which reproduce `T_par` and `T_perp` through eq. AB.
fn friction_form_noise(fpar: &Radial, fperp: &Radial, d: f64) -> [Radial; 3] {
    [
        Radial::zero(),
        Radial::sum(fpar, d, &Radial::zero(), 0.0),
        Radial::sum(fperp, 2.0, &Radial::zero(), 0.0),
    ]
}

/// The sub-intervals of (0, rc) where `f < 0`, located to 1e-9 rc by bisection.
fn negative_ranges(f: impl Fn(f64) -> f64, rc: f64) -> Vec<(f64, f64)> {
    let n = 4000;
    let xs: Vec<f64> = (0..=n).map(|k| rc * (k as f64 + 0.5) / (n as f64 + 1.0)).collect();
    let neg: Vec<bool> = xs.iter().map(|&r| f(r) < -1e-12 * (1.0 + f(r).abs())).collect();
    let refine = |mut a: f64, mut b: f64| {
        // f(a) and f(b) differ in sign class; find the boundary.
        let na = f(a) < 0.0;
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if (f(m) < 0.0) == na {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    };
    let mut out = vec![];
    let mut k = 0;
    while k < xs.len() {
        if neg[k] {
            let start = if k == 0 { 0.0 } else { refine(xs[k - 1], xs[k]) };
            let mut e = k;
            while e + 1 < xs.len() && neg[e + 1] {
                e += 1;
            }
            let end = if e + 1 == xs.len() {
                rc
            } else {
                refine(xs[e], xs[e + 1])
            };
            out.push((start, end));
            k = e + 1;
        } else {
            k += 1;
        }
    }
    out
}

/// The resolved model of a whole system: types and every pair of types.
#[derive(Clone, Debug)]
pub struct Model {
    /// Dimension D.
    pub dimension: usize,
    /// k_B T.
    pub kt: f64,
    /// The particle types.
    pub types: Vec<ParticleType>,
    /// `pairs[a * ntypes + b]`, symmetric.
    pub pairs: Vec<PairModel>,
    /// The largest cutoff.
    pub max_cutoff: f64,
    /// The smallest cutoff.
    pub min_cutoff: f64,
}

impl Model {
    /// Resolve a stated model, checking that every pair of types is given once and
    /// that thermal noise is consistent.
    pub fn new(spec: &ModelSpec) -> Result<Model, ModelError> {
        let nt = spec.types.len();
        if nt == 0 {
            return Err(ModelError(
                "no particle types: give at least one [[types]] entry".into(),
            ));
        }
        let mut slots: Vec<Option<PairModel>> = vec![None; nt * nt];
        for p in &spec.pairs {
            let (a, b) = p.types;
            if a >= nt || b >= nt {
                return Err(ModelError(format!("pair ({a}, {b}) names a type that does not exist")));
            }
            if slots[a * nt + b].is_some() {
                return Err(ModelError(format!(
                    "the pair of types (\"{}\", \"{}\") is given twice in [[pairs]]",
                    spec.types[a].name, spec.types[b].name
                )));
            }
            let mass = 0.5 * (spec.types[a].mass + spec.types[b].mass);
            let pm = PairModel::new(p, spec.dimension, spec.kt, spec.number_density, mass).map_err(|e| {
                ModelError(format!(
                    "pair (\"{}\", \"{}\"): {}",
                    spec.types[a].name, spec.types[b].name, e.0
                ))
            })?;
            slots[a * nt + b] = Some(pm.clone());
            slots[b * nt + a] = Some(pm);
        }
        let mut pairs = Vec::with_capacity(nt * nt);
        for a in 0..nt {
            for b in 0..nt {
                match &slots[a * nt + b] {
                    Some(p) => pairs.push(p.clone()),
                    None => {
                        return Err(ModelError(format!(
                            "no [[pairs]] entry for the types (\"{}\", \"{}\"): every pair of types needs one",
                            spec.types[a].name, spec.types[b].name
                        )))
                    }
                }
            }
        }
        let max_cutoff = pairs.iter().map(|p| p.cutoff).fold(0.0, f64::max);
        let min_cutoff = pairs.iter().map(|p| p.cutoff).fold(f64::INFINITY, f64::min);
        Ok(Model {
            dimension: spec.dimension,
            kt: spec.kt,
            types: spec.types.clone(),
            pairs,
            max_cutoff,
            min_cutoff,
        })
    }

    /// Whether every pair model is central: no pair reads the spins or exerts a torque.
    pub fn central(&self) -> bool {
        self.pairs.iter().all(|m| m.central)
    }

    /// The number of types.
    pub fn ntypes(&self) -> usize {
        self.types.len()
    }

    /// The resolved interaction of types `a` and `b`.
    #[inline(always)]
    pub fn pair(&self, a: usize, b: usize) -> &PairModel {
        &self.pairs[a * self.types.len() + b]
    }

    /// A table of the resolved model of every pair of types at `samples` values of
    /// r in [0, r_c), for `fpmd check` and summaries.
    pub fn describe(&self, samples: usize) -> Vec<PairDescription> {
        let nt = self.ntypes();
        let mut out = vec![];
        for a in 0..nt {
            for b in a..nt {
                let p = self.pair(a, b);
                let rows = (0..samples)
                    .map(|k| {
                        let r = p.cutoff * (k as f64 + 0.5) / samples as f64;
                        let fpar = p.friction_par.value(r, p.cutoff);
                        let fperp = p.friction_perp.value(r, p.cutoff);
                        ResolvedRow {
                            r,
                            potential: p.potential(r),
                            force: p.conservative.force.value(r, p.cutoff),
                            friction_par: fpar,
                            friction_perp: fperp,
                            t_par: fpar / p.mass,
                            t_perp: fperp / p.mass,
                        }
                    })
                    .collect();
                out.push(PairDescription {
                    types: [self.types[a].name.clone(), self.types[b].name.clone()],
                    form: p.form.to_string(),
                    cutoff: p.cutoff,
                    mass: p.mass,
                    noise_consistent: p.negative_friction_ranges().is_empty(),
                    rows,
                });
            }
        }
        out
    }

    /// An estimate of the largest stable time step for velocity-Verlet-type
    /// integration at number density `n` (see [`TimestepEstimate`]).
    pub fn estimate_timestep(&self, n: f64) -> TimestepEstimate {
        let d = self.dimension as f64;
        let mut omega2: f64 = 0.0;
        let mut rate: f64 = 0.0;
        let nt = self.ntypes();
        for a in 0..nt {
            for b in 0..nt {
                let p = self.pair(a, b);
                let (ta, tb) = (&self.types[a], &self.types[b]);
                let mob_par = 1.0 / ta.mass + 1.0 / tb.mass;
                let inv_i = ta.inertia.map_or(0.0, |i| 1.0 / i) + tb.inertia.map_or(0.0, |i| 1.0 / i);
                let m = ta.mass;
                let rc = p.cutoff;
                let steps = 400;
                let h = rc / steps as f64;
                let (mut iw, mut ir) = (0.0, 0.0);
                for k in 0..steps {
                    let r = (k as f64 + 0.5) * h;
                    let shell = if self.dimension == 2 {
                        std::f64::consts::TAU * r
                    } else {
                        4.0 * std::f64::consts::PI * r * r
                    };
                    let f = p.conservative.force.value(r, rc);
                    let fp = (p.conservative.force.value((r + 1e-4 * rc).min(rc), rc)
                        - p.conservative.force.value((r - 1e-4 * rc).max(0.0), rc))
                        / (2e-4 * rc);
                    iw += shell * (fp.abs() + (d - 1.0) * (f / r).abs()) / d;
                    let mob_perp = mob_par + r * r / 4.0 * inv_i;
                    let fpar = p.friction_par.value(r, rc).abs();
                    let fperp = p.friction_perp.value(r, rc).abs();
                    ir += shell * (fpar * mob_par + (d - 1.0) * fperp * mob_perp) / d;
                }
                omega2 = omega2.max(n * iw * h / m);
                rate = rate.max(n * ir * h);
            }
        }
        TimestepEstimate {
            conservative: if omega2 > 0.0 {
                2.0 / omega2.sqrt()
            } else {
                f64::INFINITY
            },
            friction: if rate > 0.0 { 2.0 / rate } else { f64::INFINITY },
        }
    }
}

/// Stability estimates for an explicit integrator.
///
/// * `conservative = 2/ω`, with `ω² = (n/m) ∫ (|F'| + (D-1)|F/r|)/D dV` an Einstein
///   frequency bound (g(r) = 1, absolute values): the velocity-Verlet limit for a
///   harmonic mode of that frequency.
/// * `friction = 2/λ`, with `λ = n ∫ (f_par Mob_par + (D-1) f_perp Mob_perp)/D dV` the
///   relaxation rate of the contact velocity, `Mob` the pair mobilities of docs/model.md §5
///   (spins make `Mob_perp` large when I is small).
///
/// The temperature error grows well below either limit (Groot–Warren DPD at dt = 0.04,
/// about 0.3 of the conservative limit, runs about 2 % hot): these are limits, not advice.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TimestepEstimate {
    /// The conservative-force limit 2/ω.
    pub conservative: f64,
    /// The friction limit 2/λ.
    pub friction: f64,
}

impl TimestepEstimate {
    /// The smaller of the two limits.
    pub fn limit(&self) -> f64 {
        self.conservative.min(self.friction)
    }
}

/// The resolved model of one pair of types, tabulated.
#[derive(Clone, Debug, Serialize)]
pub struct PairDescription {
    /// The two type names.
    pub types: [String; 2],
    /// The stated form.
    pub form: String,
    /// The cutoff.
    pub cutoff: f64,
    /// The mass m used to express T = f / m.
    pub mass: f64,
    /// Whether T(r) is positive semi-definite for every r.
    pub noise_consistent: bool,
    /// Samples.
    pub rows: Vec<ResolvedRow>,
}

/// One sample of a resolved pair model.
#[derive(Clone, Debug, Serialize)]
pub struct ResolvedRow {
    /// r.
    pub r: f64,
    /// V(r).
    pub potential: f64,
    /// -V'(r).
    pub force: f64,
    /// γ m T_par(r).
    pub friction_par: f64,
    /// γ m T_perp(r).
    pub friction_perp: f64,
    /// γ T_par(r) = friction_par / m.
    pub t_par: f64,
    /// γ T_perp(r).
    pub t_perp: f64,
}
