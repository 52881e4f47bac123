//! Shear and rotational viscosities from the Green–Kubo integrals of the
//! pressure-tensor autocorrelation (Allen & Tildesley, *Computer Simulation of
//! Liquids*, 2nd ed., eq. 2.119; for DPD, Ernst & Brito, Phys. Rev. E 72, 061102
//! (2005)):
//!
//! ```text
//! η   = V / (k_B T) ∫_0^∞ ⟨P_xy(0) P_xy(t)⟩ dt,     P = (Π + Πᵀ)/2,
//! η_r = V / (k_B T) ∫_0^∞ ⟨A_xy(0) A_xy(t)⟩ dt,     A = (Π − Πᵀ)/2,
//! ```
//!
//! with `Π` the full pressure tensor of docs/model.md §6 (kinetic + conservative +
//! dissipative + random). Π is not symmetric in the FPM: its antisymmetric part `A` is
//! minus the torque density on the spins. In an isotropic fluid without handedness
//! `P_xy` and `A_xy` do not correlate (the mirror x ↔ y keeps one and flips the
//! other), so the integral of `⟨Π_yx(0) Π_yx(t)⟩`, the flux of x-momentum across
//! y-planes that a shear flow sees, is `η + η_r` ([`GreenKuboResult::flow_viscosity`],
//! to compare with the Lees–Edwards and Poiseuille viscosities). Where spins are
//! frozen, `η_r` is the rotational viscosity and the flow sees `η + η_r`. Where every
//! particle's spin is free, `V A` is the rate of change of the total spin, so the
//! integral of its autocorrelation returns to zero at long lags and the flow sees `η`
//! (docs/model.md §6).
//!
//! Each integral is the trapezoid running integral `η(t)`, reported at every lag so
//! that its plateau can be judged; the value is the one at the largest lag.
//!
//! **Components.** [`ShearComponents::OffDiagonal`] (the default) averages the
//! autocorrelations of the independent off-diagonal components: `P_xy` in 2D;
//! `P_xy, P_xz, P_yz` in 3D. [`ShearComponents::Traceless`] uses the whole traceless
//! symmetric part `P° = P - (tr P / d) 1`: for an isotropic fluid
//! `∫⟨P°_αβ(0) P°_γδ(t)⟩ dt = (k_B T η / V)(δ_αγ δ_βδ + δ_αδ δ_βγ - (2/d) δ_αβ δ_γδ)`, so
//! `η = V / ((d-1)(d+2) k_B T) ∫ Σ_αβ ⟨P°_αβ(0) P°_αβ(t)⟩ dt` (the divisor is 10 in 3D,
//! 4 in 2D), which adds the normal-stress differences such as `(P_xx - P_yy)/2`.
//!
//! **The random stress is white.** The pairwise noise of one step,
//! `F~ ∝ ξ / sqrt(dt)` (docs/model.md §2), is independent from step to step, so its stress
//! has the autocorrelation `Q δ(t)`, represented on the time grid as `Q/dt` at lag 0 and
//! 0 elsewhere. Its share of the one-sided integral is the half delta `Q/2`, and the
//! trapezoid weight `Δ/2` at lag 0 gives exactly that, `(Δ/2)(Q/dt) = Q/2`, only when
//! the sampling interval `Δ` equals the timestep `dt`. Sampled every m steps, the
//! lag-0 value is still `Q/dt` but the weight becomes `m dt / 2`: the noise share
//! would be m times too large. So when the series includes the random stress it must
//! be sampled every step; [`GreenKubo::new`] refuses anything else.
//!
//! Errors: blocks of the run, as in [`crate::correlation`].

use crate::blocks::BlockCurves;
use crate::correlation::{scale, Autocorrelation, CorrelationResult, CorrelationSettings};
use crate::{write_table, Estimate, SettingError};
use fpmd_core::math::{Dim, Vect};
use fpmd_core::virial::Tensor;
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;

/// Which components of the symmetric pressure tensor are averaged.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShearComponents {
    /// The independent off-diagonal components (xy; or xy, xz, yz).
    #[default]
    OffDiagonal,
    /// The whole traceless symmetric part (adds the normal-stress differences).
    Traceless,
}

/// What the Green–Kubo integral needs to know.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GreenKuboSettings {
    /// The volume V (area in 2D).
    pub volume: f64,
    /// The thermal energy k_B T.
    pub kt: f64,
    /// The integration timestep dt.
    pub timestep: f64,
    /// Steps between two samples (must be 1 when the random stress is included).
    pub sample_every: u64,
    /// The largest lag, in samples.
    pub max_lag: usize,
    /// The components averaged.
    pub components: ShearComponents,
    /// Whether the sampled tensor includes the random (noise) part.
    pub includes_random_stress: bool,
}

/// The streaming Green–Kubo viscosity.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct GreenKubo<D: Dim> {
    settings: GreenKuboSettings,
    acf: Autocorrelation<Vect<1>>,
    /// `sqrt(K w_c / W)` per channel: scales each channel so that the average over the
    /// K channels is the weighted isotropic average of the module docs.
    factors: Vec<f64>,
    /// The autocorrelation of the antisymmetric part, `A_xy` (or `A_xy, A_xz, A_yz`);
    /// absent in the state of a checkpoint from a version that did not measure it.
    #[serde(default)]
    antisymmetric: Option<Autocorrelation<Vect<1>>>,
    #[serde(skip)]
    _dim: PhantomData<D>,
}

impl<D: Dim> GreenKubo<D> {
    /// The bytes that a Green–Kubo measurement up to `max_lag` samples will come to
    /// hold (both autocorrelations), saturating.
    pub fn memory_bytes(max_lag: usize, components: ShearComponents) -> u64 {
        let d = D::D;
        let off = d * (d - 1) / 2;
        let symmetric = match components {
            ShearComponents::OffDiagonal => off,
            ShearComponents::Traceless => off + d,
        };
        let grid = CorrelationSettings {
            max_lag,
            origin_every: 1,
            interval: 1.0,
        };
        Autocorrelation::<Vect<1>>::memory_bytes(symmetric, &grid)
            .saturating_add(Autocorrelation::<Vect<1>>::memory_bytes(off, &grid))
    }

    /// A Green–Kubo measurement; refuses sampling intervals other than the timestep
    /// when the random stress is included (see the module docs).
    pub fn new(settings: GreenKuboSettings) -> Result<Self, SettingError> {
        let positive = |name: &str, x: f64| {
            if x > 0.0 && x.is_finite() {
                Ok(())
            } else {
                Err(SettingError(format!("green_kubo.{name} = {x}: must be positive")))
            }
        };
        positive("volume", settings.volume)?;
        positive("kT", settings.kt)?;
        positive("timestep", settings.timestep)?;
        if settings.max_lag == 0 {
            return Err(SettingError("green_kubo.max_lag = 0: must be at least 1".into()));
        }
        if settings.sample_every == 0 {
            return Err(SettingError("green_kubo.sample_every = 0: must be at least 1".into()));
        }
        if settings.includes_random_stress && settings.sample_every != 1 {
            return Err(SettingError(format!(
                "green_kubo.sample_every = {}: the random stress is white noise, whose \
                 Green–Kubo share (a half delta at lag 0) is right only when the pressure \
                 tensor is sampled every step; set sample_every = 1",
                settings.sample_every
            )));
        }
        let d = D::D;
        let (channels, weights): (usize, Vec<f64>) = match settings.components {
            ShearComponents::OffDiagonal => (d * (d - 1) / 2, vec![1.0; d * (d - 1) / 2]),
            ShearComponents::Traceless => {
                let off = d * (d - 1) / 2;
                let mut w = vec![2.0; off];
                w.resize(off + d, 1.0);
                (off + d, w)
            }
        };
        let total: f64 = match settings.components {
            ShearComponents::OffDiagonal => channels as f64,
            ShearComponents::Traceless => ((d - 1) * (d + 2)) as f64,
        };
        let factors = weights.iter().map(|w| (channels as f64 * w / total).sqrt()).collect();
        let correlation = CorrelationSettings {
            max_lag: settings.max_lag,
            origin_every: 1,
            interval: settings.timestep * settings.sample_every as f64,
        };
        let acf = |channels| {
            Autocorrelation::new(channels, correlation.clone()).map_err(|e| SettingError(format!("green_kubo: {e}")))
        };
        Ok(GreenKubo {
            acf: acf(channels)?,
            antisymmetric: Some(acf(d * (d - 1) / 2)?),
            settings,
            factors,
            _dim: PhantomData,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &GreenKuboSettings {
        &self.settings
    }

    /// Add the full pressure tensor of the next sample (first D×D entries used).
    pub fn sample(&mut self, pressure: &Tensor) {
        self.sample_parts(&[pressure]);
    }

    /// Add the next sample given as parts of the pressure tensor (kinetic,
    /// conservative, dissipative, random), summed here.
    pub fn sample_parts(&mut self, parts: &[&Tensor]) {
        let d = D::D;
        let mut p = [[0.0; 3]; 3];
        for part in parts {
            for a in 0..d {
                for b in 0..d {
                    p[a][b] += part[a][b];
                }
            }
        }
        let mut sym = [[0.0; 3]; 3];
        for a in 0..d {
            for b in 0..d {
                sym[a][b] = 0.5 * (p[a][b] + p[b][a]);
            }
        }
        let mut channels = Vec::with_capacity(self.factors.len());
        for a in 0..d {
            for b in a + 1..d {
                channels.push(sym[a][b]);
            }
        }
        if self.settings.components == ShearComponents::Traceless {
            let trace = (0..d).map(|a| sym[a][a]).sum::<f64>() / d as f64;
            for a in 0..d {
                channels.push(sym[a][a] - trace);
            }
        }
        let values: Vec<Vect<1>> = channels.iter().zip(&self.factors).map(|(x, f)| Vect([x * f])).collect();
        self.acf.sample(&values);
        if let Some(acf) = &mut self.antisymmetric {
            let mut values = Vec::with_capacity(d * (d - 1) / 2);
            for a in 0..d {
                for b in a + 1..d {
                    values.push(Vect([0.5 * (p[a][b] - p[b][a])]));
                }
            }
            acf.sample(&values);
        }
    }

    /// The number of samples so far.
    pub fn samples(&self) -> u64 {
        self.acf.samples()
    }

    /// The viscosities, their running integrals and the stress autocorrelations.
    pub fn finish(&self) -> GreenKuboResult {
        let acf = self.acf.finish();
        let factor = self.settings.volume / self.settings.kt;
        let running = |c: &CorrelationResult| c.running_integral.iter().map(|e| scale(*e, factor)).collect();
        let rotational = self.antisymmetric.as_ref().map(|a| {
            let anti = a.finish();
            // The flow's integrand, ⟨P P⟩ + ⟨A A⟩, block by block, so that its error
            // is that of the sum.
            let sum = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a + b).collect::<Vec<f64>>();
            let (s, t) = (&acf.blocks, &anti.blocks);
            let curves = BlockCurves {
                mean: sum(&s.mean, &t.mean),
                blocks: s.blocks.iter().zip(&t.blocks).map(|(x, y)| sum(x, y)).collect(),
                samples: s.samples,
            };
            let flow = CorrelationResult::from_curves(curves, acf.interval, acf.components);
            Rotational {
                viscosity: scale(anti.integral, factor),
                running_viscosity: running(&anti),
                flow_viscosity: scale(flow.integral, factor),
                running_flow_viscosity: running(&flow),
            }
        });
        GreenKuboResult {
            viscosity: scale(acf.integral, factor),
            running_viscosity: running(&acf),
            components: self.settings.components,
            stress_autocorrelation: acf,
            rotational,
        }
    }
}

/// What the antisymmetric stress adds, from [`GreenKubo::finish`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Rotational {
    /// `η_r`, the running integral of `⟨A A⟩` at the largest lag.
    pub viscosity: Estimate,
    /// `η_r(t_l)`, l = 0..=max_lag.
    pub running_viscosity: Vec<Estimate>,
    /// `η + η_r`, the integral of `⟨Π_yx Π_yx⟩`: the viscosity a shear flow sees.
    pub flow_viscosity: Estimate,
    /// `η(t_l) + η_r(t_l)`, l = 0..=max_lag.
    pub running_flow_viscosity: Vec<Estimate>,
}

/// The Green–Kubo viscosities, from [`GreenKubo::finish`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GreenKuboResult {
    /// `η`, the shear viscosity: the running integral of `⟨P P⟩` at the largest lag.
    pub viscosity: Estimate,
    /// `η(t_l) = V/(k_B T) ∫_0^{t_l} ⟨P(0) P(t)⟩ dt`, l = 0..=max_lag.
    pub running_viscosity: Vec<Estimate>,
    /// The components averaged.
    pub components: ShearComponents,
    /// `⟨P(0) P(t)⟩` averaged over the components, with its decay times.
    pub stress_autocorrelation: CorrelationResult,
    /// The rotational viscosity and the flow's (absent when continued from a
    /// checkpoint of a version that did not measure the antisymmetric stress).
    pub rotational: Option<Rotational>,
}

impl GreenKuboResult {
    /// `η + η_r`, the viscosity that a shear flow sees (docs/model.md §6).
    pub fn flow_viscosity(&self) -> Option<Estimate> {
        self.rotational.as_ref().map(|r| r.flow_viscosity)
    }

    /// The lag times.
    pub fn times(&self) -> Vec<f64> {
        self.stress_autocorrelation.times()
    }

    /// Write the table as CSV: `t, acf, acf_err, eta, eta_err`, one row per lag, and
    /// `eta_r, eta_r_err, eta_flow, eta_flow_err` where the rotational part was measured.
    pub fn write_csv<W: std::io::Write>(&self, w: W) -> std::io::Result<()> {
        let mut names = vec!["t", "acf", "acf_err", "eta", "eta_err"];
        if self.rotational.is_some() {
            names.extend(["eta_r", "eta_r_err", "eta_flow", "eta_flow_err"]);
        }
        let columns: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let c = &self.stress_autocorrelation.function;
        let rows: Vec<Vec<f64>> = self
            .times()
            .into_iter()
            .enumerate()
            .map(|(l, t)| {
                let mut row = vec![
                    t,
                    c[l].mean,
                    c[l].stderr,
                    self.running_viscosity[l].mean,
                    self.running_viscosity[l].stderr,
                ];
                if let Some(r) = &self.rotational {
                    let (a, f) = (r.running_viscosity[l], r.running_flow_viscosity[l]);
                    row.extend([a.mean, a.stderr, f.mean, f.stderr]);
                }
                row
            })
            .collect();
        write_table(w, &columns, &rows)
    }
}
