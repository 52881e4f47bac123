//! `[analysis]`: what `fpmd run` measures during the production part of a run (the
//! steps after `run.equilibration`), and its validation.
//!
//! Every measurement is optional. The keys say how often to sample (`every`, in steps),
//! how finely to bin and how far to correlate; [`AnalysisConfig::resolve`] checks them
//! against the box, the dimension and the driving of `[flow]`, and gives an
//! [`AnalysisPlan`] for [`crate::measure`]. The correlation measurements (velocity and
//! spin autocorrelation, mean-square displacement, Green–Kubo) are properties of the
//! fluid at equilibrium, so they are refused when `[flow]` drives it; under shear the
//! viscosity comes from the Lees–Edwards stress instead (always measured when
//! `flow.shear_rate` is set).

use super::{ConfigError, Flow};
use fpmd_analysis::correlation::{Autocorrelation, CorrelationSettings};
use fpmd_analysis::green_kubo::{GreenKubo, ShearComponents};
use fpmd_analysis::msd::Msd;
use fpmd_analysis::polymer::{ChainSettings, ChainStatics};
use fpmd_analysis::profile::Profile;
use fpmd_analysis::rdf::Rdf;
use fpmd_core::math::{Dim, D2, D3};
use serde::{Deserialize, Serialize};

fn err<T>(msg: impl Into<String>) -> Result<T, ConfigError> {
    Err(ConfigError(msg.into()))
}

/// `[analysis]`.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnalysisConfig {
    /// Profiles along an axis: density, velocity, spin, temperature, shear stress.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<ProfileConfig>,
    /// The radial distribution function g(r).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rdf: Option<RdfConfig>,
    /// Velocity (and spin) autocorrelation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vacf: Option<VacfConfig>,
    /// Mean-square displacement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub msd: Option<MsdConfig>,
    /// Green–Kubo viscosity.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub green_kubo: Option<GreenKuboConfig>,
    /// Chain statics: bond length, end-to-end distance, radius of gyration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polymer: Option<PolymerConfig>,
    /// The free rigid bodies' mean-square displacement and the correlation of their
    /// axes (translational and rotational diffusion), on the grid of `analysis.msd`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bodies: Option<MsdConfig>,
}

/// `analysis.polymer`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PolymerConfig {
    /// Steps between samples (default 10).
    #[serde(default = "default_profile_every")]
    pub every: u64,
    /// Bins of the bond-length histogram (default 100).
    #[serde(default = "default_rdf_bins")]
    pub bins: usize,
    /// The longest bond of the histogram (default: the largest FENE extension, or
    /// for harmonic bonds r0 + 6 √(kT/k)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_max: Option<f64>,
    /// The largest lag of the end-to-end vector autocorrelation, in samples (none: not
    /// measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_lag: Option<usize>,
    /// Samples between its time origins (default: max_lag / 20, rounded up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_every: Option<usize>,
}

/// `analysis.profile`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProfileConfig {
    /// "x", "y" or "z" (default "y", the gradient axis of shear and Poiseuille flow).
    #[serde(default = "default_axis")]
    pub axis: String,
    /// The number of slabs (default 20).
    #[serde(default = "default_profile_bins")]
    pub bins: usize,
    /// Steps between samples (default 10).
    #[serde(default = "default_profile_every")]
    pub every: u64,
    /// Whether to measure the shear-stress profile (default true).
    #[serde(default = "default_true")]
    pub stress: bool,
}

/// `analysis.rdf`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RdfConfig {
    /// The largest distance, at most half the shortest box edge.
    pub r_max: f64,
    /// The number of distance bins (default 100).
    #[serde(default = "default_rdf_bins")]
    pub bins: usize,
    /// Steps between samples (default 100).
    #[serde(default = "default_rdf_every")]
    pub every: u64,
    /// Also the partial g_ab of every pair of types (default false).
    #[serde(default)]
    pub partial: bool,
}

/// `analysis.vacf`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VacfConfig {
    /// The largest lag, in samples.
    pub max_lag: usize,
    /// Steps between samples (default 1).
    #[serde(default = "default_one")]
    pub every: u64,
    /// Samples between time origins (default: max_lag / 20, rounded up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_every: Option<usize>,
}

/// `analysis.msd`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MsdConfig {
    /// The largest lag, in samples.
    pub max_lag: usize,
    /// Steps between samples (default 10).
    #[serde(default = "default_profile_every")]
    pub every: u64,
    /// Samples between time origins (default: max_lag / 20, rounded up).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin_every: Option<usize>,
    /// The lags `[first, last]` of the straight-line fit (default: the second half).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<Vec<usize>>,
}

/// `analysis.green_kubo`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GreenKuboConfig {
    /// The largest lag, in steps (the pressure tensor is sampled every step).
    pub max_lag: usize,
    /// "off-diagonal" (default) or "traceless".
    #[serde(default = "default_components")]
    pub components: String,
}

fn default_axis() -> String {
    "y".into()
}
fn default_profile_bins() -> usize {
    20
}
fn default_profile_every() -> u64 {
    10
}
fn default_true() -> bool {
    true
}
fn default_rdf_bins() -> usize {
    100
}
fn default_rdf_every() -> u64 {
    100
}
fn default_one() -> u64 {
    1
}
fn default_components() -> String {
    "off-diagonal".into()
}

/// What to measure, validated: the input of [`crate::measure::Measurements`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AnalysisPlan {
    /// Profiles.
    pub profile: Option<ProfilePlan>,
    /// g(r).
    pub rdf: Option<RdfPlan>,
    /// Velocity and spin autocorrelation.
    pub vacf: Option<CorrelationPlan>,
    /// Mean-square displacement.
    pub msd: Option<MsdPlan>,
    /// Green–Kubo viscosity.
    pub green_kubo: Option<GreenKuboPlan>,
    /// Chain statics (absent from the checkpoints of runs without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub polymer: Option<PolymerPlan>,
    /// The free bodies' displacement and orientation (absent from the checkpoints of
    /// runs without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bodies: Option<MsdPlan>,
}

/// Chain statics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolymerPlan {
    /// Steps between samples.
    pub every: u64,
    /// The bond-length histogram.
    pub settings: ChainSettings,
    /// The end-to-end vector autocorrelation (its grid: `every` is the plan's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acf: Option<CorrelationPlan>,
}

/// Profiles along `axis`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfilePlan {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Slabs.
    pub bins: usize,
    /// Steps between samples.
    pub every: u64,
    /// The shear-stress profile too.
    pub stress: bool,
}

/// g(r).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RdfPlan {
    /// The largest distance.
    pub r_max: f64,
    /// Bins.
    pub bins: usize,
    /// Steps between samples.
    pub every: u64,
    /// Types for the partial functions (1: the total only).
    pub types: usize,
}

/// A correlation function on a grid of samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CorrelationPlan {
    /// The largest lag, in samples.
    pub max_lag: usize,
    /// Steps between samples.
    pub every: u64,
    /// Samples between time origins.
    pub origin_every: usize,
}

/// The mean-square displacement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MsdPlan {
    /// The time grid.
    pub grid: CorrelationPlan,
    /// The fitted lags (None: the second half).
    pub fit: Option<(usize, usize)>,
}

/// Green–Kubo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GreenKuboPlan {
    /// The largest lag, in steps.
    pub max_lag: usize,
    /// The components averaged.
    pub components: ShearComponents,
}

impl AnalysisPlan {
    /// The memory each measurement will hold, by configuration key, for `n` particles
    /// in `d` dimensions (the spin autocorrelation counted as if every particle had a
    /// spin): what the memory check adds to the particles' own.
    pub fn memory_bytes(&self, n: usize, d: usize) -> Vec<(&'static str, u64)> {
        if d == 2 {
            self.memory_in::<D2>(n)
        } else {
            self.memory_in::<D3>(n)
        }
    }

    fn memory_in<D: Dim>(&self, n: usize) -> Vec<(&'static str, u64)> {
        let mut out = vec![];
        if let Some(p) = &self.profile {
            out.push(("analysis.profile", Profile::<D>::memory_bytes(p.bins, p.stress)));
        }
        if let Some(r) = &self.rdf {
            out.push(("analysis.rdf", Rdf::<D>::memory_bytes(r.bins, r.types)));
        }
        let grid = |c: &CorrelationPlan| CorrelationSettings {
            max_lag: c.max_lag,
            origin_every: c.origin_every,
            interval: 1.0,
        };
        if let Some(v) = &self.vacf {
            let g = grid(v);
            let bytes = Autocorrelation::<D::Vector>::memory_bytes(n, &g)
                .saturating_add(Autocorrelation::<D::Spin>::memory_bytes(n, &g));
            out.push(("analysis.vacf", bytes));
        }
        if let Some(m) = &self.msd {
            out.push(("analysis.msd", Msd::<D>::memory_bytes(n, &grid(&m.grid))));
        }
        if let Some(g) = &self.green_kubo {
            out.push((
                "analysis.green_kubo",
                GreenKubo::<D>::memory_bytes(g.max_lag, g.components),
            ));
        }
        if let Some(p) = &self.polymer {
            let mut bytes = ChainStatics::memory_bytes(p.settings.bins, 16);
            if let Some(c) = &p.acf {
                // At most n/2 chains (of two beads or more).
                bytes = bytes.saturating_add(Autocorrelation::<D::Vector>::memory_bytes(n / 2, &grid(c)));
            }
            out.push(("analysis.polymer", bytes));
        }
        out
    }
}

/// What `[analysis]` is checked against.
pub(super) struct Context<'a> {
    pub dimension: usize,
    pub box_lengths: &'a [f64],
    pub periodic: &'a [bool; 3],
    pub flow: &'a Flow,
    pub kt: f64,
    pub types: usize,
    /// Steps after equilibration.
    pub production: u64,
    /// The default longest bond of the bond-length histogram (`None`: no bonds).
    pub bond_reach: Option<f64>,
    /// The number of rigid bodies that move (not `fixed`).
    pub free_bodies: usize,
}

impl Context<'_> {
    /// The `[flow]` key that drives the fluid out of equilibrium, if any.
    fn driving(&self) -> Option<&'static str> {
        if self.flow.shear_rate != 0.0 {
            Some("flow.shear_rate")
        } else if self.flow.poiseuille_force != 0.0 {
            Some("flow.poiseuille_force")
        } else if self.flow.body_force.iter().flatten().any(|&f| f != 0.0) {
            Some("flow.body_force")
        } else {
            None
        }
    }

    fn equilibrium(&self, key: &str, what: &str) -> Result<(), ConfigError> {
        match self.driving() {
            None => Ok(()),
            Some(by) => err(format!(
                "analysis.{key} needs an equilibrium run, but {by} drives the fluid: {what} is defined at \
                 equilibrium (remove analysis.{key}, or run without [flow]){}",
                if by == "flow.shear_rate" {
                    "; under shear, summary.json gives the viscosity from the Lees–Edwards stress"
                } else {
                    ""
                }
            )),
        }
    }
}

fn at_least_one(key: &str, x: u64) -> Result<(), ConfigError> {
    if x == 0 {
        err(format!("{key} = 0: must be at least 1"))
    } else {
        Ok(())
    }
}

/// The default spacing of time origins: about 20 origins within the largest lag.
fn default_origin_every(max_lag: usize) -> usize {
    max_lag.div_ceil(20).max(1)
}

impl AnalysisConfig {
    /// Validate against the system; `warnings` gets what does not stop the run.
    pub(super) fn resolve(&self, c: &Context<'_>, warnings: &mut Vec<String>) -> Result<AnalysisPlan, ConfigError> {
        let d = c.dimension;
        let mut plan = AnalysisPlan::default();
        let short = |key: &str, steps: u64, warnings: &mut Vec<String>| {
            if steps > c.production {
                warnings.push(format!(
                    "{key} spans {steps} steps, more than the {} steps after run.equilibration: the longest lags \
                     will have no samples",
                    c.production
                ));
            }
        };

        if let Some(p) = &self.profile {
            let axis = match p.axis.as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                other => {
                    return err(format!(
                        "analysis.profile.axis = \"{other}\": allowed are \"x\", \"y\"{}",
                        if d == 3 { " and \"z\"" } else { " (a 2D box has no z)" }
                    ))
                }
            };
            if axis >= d {
                return err(format!(
                    "analysis.profile.axis = \"{}\": a {d}D box has only the axes {}",
                    p.axis,
                    if d == 2 {
                        "\"x\" and \"y\""
                    } else {
                        "\"x\", \"y\" and \"z\""
                    }
                ));
            }
            at_least_one("analysis.profile.bins", p.bins as u64)?;
            at_least_one("analysis.profile.every", p.every)?;
            plan.profile = Some(ProfilePlan {
                axis,
                bins: p.bins,
                every: p.every,
                stress: p.stress,
            });
        }

        if let Some(r) = &self.rdf {
            if !(r.r_max > 0.0 && r.r_max.is_finite()) {
                return err(format!("analysis.rdf.r_max = {}: must be a finite number > 0", r.r_max));
            }
            for k in 0..d {
                if !c.periodic[k] {
                    return err(format!(
                        "analysis.rdf needs a periodic box, but system.boundary makes {} open",
                        ["x", "y", "z"][k]
                    ));
                }
                let half = 0.5 * c.box_lengths[k];
                if r.r_max > half {
                    return err(format!(
                        "analysis.rdf.r_max = {}: must be at most half the box edge along {} \
                         (system.box[{k}] / 2 = {half})",
                        r.r_max,
                        ["x", "y", "z"][k]
                    ));
                }
            }
            if c.flow.shear_rate != 0.0 {
                return err(
                    "analysis.rdf is not available under flow.shear_rate: its pair search assumes unshifted \
                     periodic images, and Lees–Edwards images are shifted",
                );
            }
            at_least_one("analysis.rdf.bins", r.bins as u64)?;
            at_least_one("analysis.rdf.every", r.every)?;
            plan.rdf = Some(RdfPlan {
                r_max: r.r_max,
                bins: r.bins,
                every: r.every,
                types: if r.partial { c.types } else { 1 },
            });
        }

        if let Some(v) = &self.vacf {
            at_least_one("analysis.vacf.max_lag", v.max_lag as u64)?;
            at_least_one("analysis.vacf.every", v.every)?;
            if let Some(o) = v.origin_every {
                at_least_one("analysis.vacf.origin_every", o as u64)?;
            }
            c.equilibrium(
                "vacf",
                "the self-diffusion coefficient from the velocity autocorrelation",
            )?;
            short(
                "analysis.vacf (max_lag × every)",
                (v.max_lag as u64).saturating_mul(v.every),
                warnings,
            );
            plan.vacf = Some(CorrelationPlan {
                max_lag: v.max_lag,
                every: v.every,
                origin_every: v.origin_every.unwrap_or(default_origin_every(v.max_lag)),
            });
        }

        // A mean-square displacement's grid and fit (`key`: "msd", "bodies"; `what` it
        // measures).
        let msd_plan =
            |key: &str, what: &str, m: &MsdConfig, warnings: &mut Vec<String>| -> Result<MsdPlan, ConfigError> {
                at_least_one(&format!("analysis.{key}.max_lag"), m.max_lag as u64)?;
                at_least_one(&format!("analysis.{key}.every"), m.every)?;
                if let Some(o) = m.origin_every {
                    at_least_one(&format!("analysis.{key}.origin_every"), o as u64)?;
                }
                let fit = match &m.fit {
                    None => None,
                    Some(f) => match f[..] {
                        [a, b] if a < b && b <= m.max_lag => Some((a, b)),
                        _ => {
                            return err(format!(
                            "analysis.{key}.fit = {f:?}: give two lags [first, last] with first < last ≤ max_lag = {}",
                            m.max_lag
                        ))
                        }
                    },
                };
                c.equilibrium(key, what)?;
                short(
                    &format!("analysis.{key} (max_lag × every)"),
                    (m.max_lag as u64).saturating_mul(m.every),
                    warnings,
                );
                Ok(MsdPlan {
                    grid: CorrelationPlan {
                        max_lag: m.max_lag,
                        every: m.every,
                        origin_every: m.origin_every.unwrap_or(default_origin_every(m.max_lag)),
                    },
                    fit,
                })
            };
        if let Some(m) = &self.msd {
            plan.msd = Some(msd_plan("msd", "self-diffusion", m, warnings)?);
        }
        if let Some(m) = &self.bodies {
            if c.free_bodies == 0 {
                return err(
                    "analysis.bodies measures the rigid bodies that move, but the configuration has none: give \
                     [[bodies]] that are not fixed",
                );
            }
            plan.bodies = Some(msd_plan("bodies", "a body's diffusion", m, warnings)?);
        }

        if let Some(g) = &self.green_kubo {
            at_least_one("analysis.green_kubo.max_lag", g.max_lag as u64)?;
            let components = match g.components.as_str() {
                "off-diagonal" => ShearComponents::OffDiagonal,
                "traceless" => ShearComponents::Traceless,
                other => {
                    return err(format!(
                        "analysis.green_kubo.components = \"{other}\": allowed are \"off-diagonal\" (P_xy, or \
                         P_xy, P_xz, P_yz; default) and \"traceless\" (the whole traceless symmetric part)"
                    ))
                }
            };
            c.equilibrium("green_kubo", "the Green–Kubo viscosity")?;
            if c.kt <= 0.0 {
                return err("analysis.green_kubo needs system.kT > 0 (η = V/kT ∫⟨P_xy(0) P_xy(t)⟩ dt)");
            }
            if (0..d).any(|k| !c.periodic[k]) {
                return err(
                    "analysis.green_kubo needs a periodic box (the pressure tensor of an open box is not that \
                     of a bulk fluid)",
                );
            }
            short("analysis.green_kubo.max_lag", g.max_lag as u64, warnings);
            plan.green_kubo = Some(GreenKuboPlan {
                max_lag: g.max_lag,
                components,
            });
        }

        if let Some(p) = &self.polymer {
            let Some(reach) = c.bond_reach else {
                return err(
                    "analysis.polymer measures chains, but the configuration has no bonds: give [[bond_types]] \
                     and [[chains]], or an [initial] file with bonds",
                );
            };
            at_least_one("analysis.polymer.every", p.every)?;
            at_least_one("analysis.polymer.bins", p.bins as u64)?;
            let r_max = p.r_max.unwrap_or(reach);
            if !(r_max.is_finite() && r_max > 0.0) {
                return err(format!("analysis.polymer.r_max = {r_max}: must be a finite number > 0"));
            }
            let acf = match p.max_lag {
                None if p.origin_every.is_some() => {
                    return err("analysis.polymer.origin_every needs max_lag (the end-to-end autocorrelation)")
                }
                None => None,
                Some(max_lag) => {
                    at_least_one("analysis.polymer.max_lag", max_lag as u64)?;
                    if let Some(o) = p.origin_every {
                        at_least_one("analysis.polymer.origin_every", o as u64)?;
                    }
                    short(
                        "analysis.polymer (max_lag × every)",
                        (max_lag as u64).saturating_mul(p.every),
                        warnings,
                    );
                    Some(CorrelationPlan {
                        max_lag,
                        every: p.every,
                        origin_every: p.origin_every.unwrap_or(default_origin_every(max_lag)),
                    })
                }
            };
            plan.polymer = Some(PolymerPlan {
                every: p.every,
                settings: ChainSettings { r_max, bins: p.bins },
                acf,
            });
        }
        Ok(plan)
    }
}
