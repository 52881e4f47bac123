//! Viscosities from non-equilibrium profiles, by weighted linear least squares.
//!
//! **Periodic Poiseuille flow** (Backer, Lowe, Hoefsloot & Iedema, J. Chem. Phys.
//! 122, 154503 (2005)). A body force per unit mass `+g` along x acts on the particles
//! with `y ∈ [0, L/2)` and `-g` on those with `y ∈ [L/2, L)`. The steady solution of
//! `η v_x'' = ∓ρ g` (ρ the mass density) that is periodic and continuous is two
//! opposite parabolas,
//!
//! ```text
//! v_x(y) = A y (L/2 - y)                    on [0, L/2),
//! v_x(y) = -A (y - L/2) (L - y)             on [L/2, L),     A = ρ g / (2η).
//! ```
//!
//! We fit `v_x = A f(y) [+ c] [+ s h(y)]`, with the shape f above, an optional uniform
//! offset c (a drift of the whole fluid) and an optional antisymmetric step s
//! (h = +1 on the first half, -1 on the second: a slip-like jump at the planes where
//! the force changes sign), weighting each slab by `1/σ²` from its error bar. Slabs
//! within `exclude` of the planes y = 0, L/2, L can be left out, where the step in the
//! force is felt over a few interaction ranges. Then `η = ρ g / (2A)` with
//! `σ_η = η σ_A / A`, and `χ²/dof` tells whether the profile is the model within its
//! error bars (≈ 1).
//!
//! **Simple shear** (Lees–Edwards). With the flow `v_x = γ̇ y` and docs/model.md §6's
//! pressure tensor `Π^{αβ} = (1/V)[Σ m v^α v^β + Σ_pairs r_ij^α F_ij^β]` (the pressure
//! convention: Π = -σ, σ the stress), a Newtonian fluid has `Π_xy = -η γ̇`, so
//!
//! ```text
//! η = -⟨Π_xy⟩ / γ̇,
//! ```
//!
//! using the symmetric part `(Π_xy + Π_yx)/2` (the antisymmetric part is the torque
//! density on the spins, zero on average in steady shear). The actual shear rate
//! follows from a straight-line fit of the measured `v_x(y)` profile ([`fit_line`]).

use crate::{Estimate, SettingError};
use fpmd_core::math::VectorOps;
use serde::Serialize;

/// A weighted linear least-squares fit `y ≈ Σ_p β_p x_p`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LeastSquares {
    /// The fitted parameters β.
    pub parameters: Vec<f64>,
    /// Their covariance matrix (from the error bars, not rescaled by χ²).
    pub covariance: Vec<Vec<f64>>,
    /// `Σ (y - ŷ)² / σ²`.
    pub chi2: f64,
    /// Points used minus parameters.
    pub dof: usize,
}

impl LeastSquares {
    /// Parameter p with its error.
    pub fn parameter(&self, p: usize) -> Estimate {
        Estimate {
            mean: self.parameters[p],
            stderr: self.covariance[p][p].sqrt(),
            samples: self.dof + self.parameters.len(),
        }
    }

    /// `χ²` per degree of freedom (NaN when there are none).
    pub fn chi2_per_dof(&self) -> f64 {
        if self.dof == 0 {
            f64::NAN
        } else {
            self.chi2 / self.dof as f64
        }
    }
}

/// Weighted least squares with design rows `basis[i]` (one value per parameter),
/// data `y` and standard errors `err`. Points whose value or error is not finite, or
/// whose error is not positive, are left out.
pub fn weighted_least_squares(basis: &[Vec<f64>], y: &[f64], err: &[f64]) -> Result<LeastSquares, SettingError> {
    assert!(
        basis.len() == y.len() && y.len() == err.len(),
        "least squares: unequal lengths"
    );
    let np = basis.first().map_or(0, |r| r.len());
    let used: Vec<usize> = (0..y.len())
        .filter(|&i| y[i].is_finite() && err[i].is_finite() && err[i] > 0.0 && basis[i].iter().all(|x| x.is_finite()))
        .collect();
    if np == 0 || used.len() < np {
        return Err(SettingError(format!(
            "least squares: {} usable points for {np} parameters",
            used.len()
        )));
    }
    let mut a = vec![vec![0.0; np]; np];
    let mut b = vec![0.0; np];
    for &i in &used {
        let w = 1.0 / (err[i] * err[i]);
        for p in 0..np {
            b[p] += w * basis[i][p] * y[i];
            for q in 0..np {
                a[p][q] += w * basis[i][p] * basis[i][q];
            }
        }
    }
    let covariance = invert(a).ok_or_else(|| SettingError("least squares: the parameters are degenerate".into()))?;
    let parameters: Vec<f64> = (0..np)
        .map(|p| (0..np).map(|q| covariance[p][q] * b[q]).sum())
        .collect();
    let chi2 = used
        .iter()
        .map(|&i| {
            let fit: f64 = (0..np).map(|p| parameters[p] * basis[i][p]).sum();
            ((y[i] - fit) / err[i]).powi(2)
        })
        .sum();
    Ok(LeastSquares {
        parameters,
        covariance,
        chi2,
        dof: used.len() - np,
    })
}

/// Gauss–Jordan inverse with partial pivoting; None if singular.
fn invert(mut a: Vec<Vec<f64>>) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let scale = a.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut inv: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| (i == j) as u8 as f64).collect())
        .collect();
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap(col, pivot);
        inv.swap(col, pivot);
        let p = a[col][col];
        for j in 0..n {
            a[col][j] /= p;
            inv[col][j] /= p;
        }
        for i in 0..n {
            if i != col {
                let f = a[i][col];
                for j in 0..n {
                    a[i][j] -= f * a[col][j];
                    inv[i][j] -= f * inv[col][j];
                }
            }
        }
    }
    Some(inv)
}

/// A straight line `y = slope x + intercept`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinearFit {
    /// The slope (for a `v_x(y)` profile: the shear rate γ̇).
    pub slope: Estimate,
    /// The intercept.
    pub intercept: Estimate,
    /// `χ²` per degree of freedom.
    pub chi2_per_dof: f64,
}

/// Weighted straight-line fit of `y(x)` with errors `err`.
///
/// ```
/// use fpmd_analysis::fit::fit_line;
/// let x = [0.0, 1.0, 2.0, 3.0];
/// let y = [1.0, 3.0, 5.0, 7.0];
/// let f = fit_line(&x, &y, &[0.1; 4]).unwrap();
/// assert!((f.slope.mean - 2.0).abs() < 1e-12 && (f.intercept.mean - 1.0).abs() < 1e-12);
/// ```
pub fn fit_line(x: &[f64], y: &[f64], err: &[f64]) -> Result<LinearFit, SettingError> {
    let basis: Vec<Vec<f64>> = x.iter().map(|&x| vec![x, 1.0]).collect();
    let ls = weighted_least_squares(&basis, y, err)?;
    Ok(LinearFit {
        slope: ls.parameter(0),
        intercept: ls.parameter(1),
        chi2_per_dof: ls.chi2_per_dof(),
    })
}

/// The setup of a periodic Poiseuille run and the fit options.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoiseuilleSettings {
    /// The box length L along the gradient axis y.
    pub length: f64,
    /// The mass density ρ.
    pub mass_density: f64,
    /// The body force per unit mass g (+g on the first half, -g on the second).
    pub acceleration: f64,
    /// Fit a uniform offset c.
    pub offset: bool,
    /// Fit an antisymmetric step s.
    pub slip: bool,
    /// Leave out slabs closer than this to the planes y = 0, L/2, L.
    pub exclude: f64,
}

/// The periodic Poiseuille shape `f(y)`: `y (L/2 - y)` on [0, L/2), `-(y - L/2)(L - y)`
/// on [L/2, L), periodic.
pub fn poiseuille_shape(y: f64, length: f64) -> f64 {
    let y = y.rem_euclid(length);
    let half = 0.5 * length;
    if y < half {
        y * (half - y)
    } else {
        -(y - half) * (length - y)
    }
}

/// The fitted periodic Poiseuille profile.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoiseuilleFit {
    /// The shear viscosity η.
    pub viscosity: Estimate,
    /// The amplitude `A = ρ g / (2η)`.
    pub amplitude: Estimate,
    /// The uniform offset c, when fitted.
    pub offset: Option<Estimate>,
    /// The antisymmetric step s, when fitted.
    pub slip: Option<Estimate>,
    /// `χ²` per degree of freedom.
    pub chi2_per_dof: f64,
    /// The degrees of freedom (slabs used minus parameters).
    pub dof: usize,
    /// The box length L.
    pub length: f64,
}

impl PoiseuilleFit {
    /// The fitted profile `v_x(y)`, e.g. as the reference curve of a plot.
    pub fn velocity(&self, y: f64) -> f64 {
        let half = 0.5 * self.length;
        let step = if y.rem_euclid(self.length) < half { 1.0 } else { -1.0 };
        self.amplitude.mean * poiseuille_shape(y, self.length)
            + self.offset.map_or(0.0, |c| c.mean)
            + self.slip.map_or(0.0, |s| s.mean * step)
    }
}

/// Fit the viscosity to a periodic Poiseuille profile `v_x(y) ± err` (slab centres y).
pub fn fit_periodic_poiseuille(
    y: &[f64],
    v: &[f64],
    err: &[f64],
    settings: &PoiseuilleSettings,
) -> Result<PoiseuilleFit, SettingError> {
    let l = settings.length;
    if !(l > 0.0 && settings.mass_density > 0.0 && settings.acceleration != 0.0) {
        return Err(SettingError(format!(
            "poiseuille: length = {l}, mass_density = {}, acceleration = {}: need L > 0, ρ > 0, g ≠ 0",
            settings.mass_density, settings.acceleration
        )));
    }
    let half = 0.5 * l;
    let mut basis = Vec::new();
    let (mut yy, mut ee) = (Vec::new(), Vec::new());
    for i in 0..y.len() {
        let u = y[i].rem_euclid(l);
        let to_plane = u.min((u - half).abs()).min(l - u);
        if to_plane < settings.exclude {
            continue;
        }
        let mut row = vec![poiseuille_shape(u, l)];
        if settings.offset {
            row.push(1.0);
        }
        if settings.slip {
            row.push(if u < half { 1.0 } else { -1.0 });
        }
        basis.push(row);
        yy.push(v[i]);
        ee.push(err[i]);
    }
    let ls = weighted_least_squares(&basis, &yy, &ee)?;
    let amplitude = ls.parameter(0);
    let eta = settings.mass_density * settings.acceleration / (2.0 * amplitude.mean);
    let mut next = 1;
    let mut take = |on: bool| {
        on.then(|| {
            next += 1;
            ls.parameter(next - 1)
        })
    };
    let offset = take(settings.offset);
    let slip = take(settings.slip);
    Ok(PoiseuilleFit {
        viscosity: Estimate {
            mean: eta,
            stderr: (eta * amplitude.stderr / amplitude.mean).abs(),
            samples: amplitude.samples,
        },
        amplitude,
        offset,
        slip,
        chi2_per_dof: ls.chi2_per_dof(),
        dof: ls.dof,
        length: l,
    })
}

/// The Lees–Edwards viscosity `η = -⟨Π_yx⟩ / γ̇` (flow x, gradient y, `v_x = γ̇ y`), with
/// the errors of the mean momentum flux `⟨Π_yx⟩` (the x-momentum carried across
/// y-planes, docs/model.md §6; not the symmetric average, since the FPM stress is not
/// symmetric) and of the shear rate (zero for the imposed rate) combined as independent.
///
/// ```
/// use fpmd_analysis::{fit::lees_edwards_viscosity, Estimate};
/// let p = Estimate { mean: -0.2, stderr: 0.01, samples: 100 };
/// let rate = Estimate { mean: 0.1, stderr: 0.0, samples: 1 };
/// let eta = lees_edwards_viscosity(p, rate);
/// assert!((eta.mean - 2.0).abs() < 1e-12 && (eta.stderr - 0.1).abs() < 1e-12);
/// ```
pub fn lees_edwards_viscosity(pressure_yx: Estimate, shear_rate: Estimate) -> Estimate {
    let g = shear_rate.mean;
    let from_p = pressure_yx.stderr / g;
    let from_g = pressure_yx.mean * shear_rate.stderr / (g * g);
    Estimate {
        mean: -pressure_yx.mean / g,
        stderr: (from_p * from_p + from_g * from_g).sqrt(),
        samples: pressure_yx.samples,
    }
}
/// The shape of the flow that the profile is fitted to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowShape {
    /// `v_x = γ̇ (y − L/2) + u_0`.
    Shear,
    /// `v_x = A f(y) + c`, f the periodic Poiseuille shape.
    Poiseuille,
}

impl FlowShape {
    /// The function of y multiplying the first parameter.
    pub fn basis(self, y: f64, length: f64) -> f64 {
        match self {
            FlowShape::Shear => y - 0.5 * length,
            FlowShape::Poiseuille => poiseuille_shape(y, length),
        }
    }
}

/// Mass-weighted least squares `v_x ≈ p0 b(y) + p1` over the particles of one sample.
pub fn fit_flow_sample<V: VectorOps>(
    positions: &[V],
    velocities: &[V],
    mass: impl Fn(usize) -> f64,
    basis: impl Fn(f64) -> f64,
) -> Option<[f64; 2]> {
    let (mut sbb, mut sb, mut sm, mut sbu, mut su) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..positions.len() {
        let (m, b, u) = (mass(i), basis(positions[i][1]), velocities[i][0]);
        sbb += m * b * b;
        sb += m * b;
        sm += m;
        sbu += m * b * u;
        su += m * u;
    }
    let det = sbb * sm - sb * sb;
    (det > 0.0).then(|| [(sbu * sm - sb * su) / det, (sbb * su - sb * sbu) / det])
}

/// `χ²` per degree of freedom of `curve` against a profile with error bars, over the
/// slabs with a positive error (`fitted` parameters).
pub fn chi2_per_dof(x: &[f64], y: &[Estimate], curve: impl Fn(f64) -> f64, fitted: usize) -> f64 {
    let used: Vec<f64> = x
        .iter()
        .zip(y)
        .filter(|(_, e)| e.mean.is_finite() && e.stderr.is_finite() && e.stderr > 0.0)
        .map(|(&x, e)| ((e.mean - curve(x)) / e.stderr).powi(2))
        .collect();
    if used.len() <= fitted {
        f64::NAN
    } else {
        used.iter().sum::<f64>() / (used.len() - fitted) as f64
    }
}
