//! The versioned TOML configuration of a run, and its validation.
//!
//! Parsing is strict: unknown keys are errors, every value is checked, and every
//! message names the key and what is allowed. [`Config::parse`] returns a [`Config`]
//! whose [`Config::model_spec`], [`Config::sim_box_lengths`], [`Config::settings`] and
//! [`Config::type_counts`] feed the core directly. The README documents every key.

use fpmd_core::model::{Amplitude, Conservative, Dissipation, ModelSpec, NoiseForm, PairSpec, ParticleType, Weight};
use fpmd_core::simulation::{Integrator, Settings, SplitOrder};
use serde::{Deserialize, Serialize};

/// The configuration format version this program reads.
pub const CONFIG_VERSION: u32 = 1;

/// A configuration error: one message for the user.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError(pub String);

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ConfigError {}

fn err<T>(msg: impl Into<String>) -> Result<T, ConfigError> {
    Err(ConfigError(msg.into()))
}

/// A whole configuration file.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Format version (must be 1).
    pub version: u32,
    /// The system: dimension, box, density, temperature, seed.
    pub system: SystemConfig,
    /// Particle types.
    pub types: Vec<TypeConfig>,
    /// Interactions, one per unordered pair of types.
    pub pairs: Vec<PairConfig>,
    /// The integrator.
    pub integrator: IntegratorConfig,
    /// Run length and output intervals.
    pub run: RunConfig,
}

/// `[system]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    /// 2 or 3.
    pub dimension: usize,
    /// Edge lengths, one per dimension.
    #[serde(rename = "box")]
    pub box_lengths: Vec<f64>,
    /// "periodic" (default), "open", or an array of those, one per axis.
    #[serde(default)]
    pub boundary: Option<toml::Value>,
    /// Particles per unit volume (exclusive with `particles`).
    #[serde(default)]
    pub number_density: Option<f64>,
    /// The number of particles (exclusive with `number_density`).
    #[serde(default)]
    pub particles: Option<u64>,
    /// Thermal energy k_B T (≥ 0; 0 switches the noise off).
    #[serde(rename = "kT")]
    pub kt: f64,
    /// The random seed (0 ≤ seed < 2^56).
    pub seed: u64,
}

/// `[[types]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TypeConfig {
    /// A unique name.
    pub name: String,
    /// Mass (> 0).
    pub mass: f64,
    /// Moment of inertia (> 0), or "frozen" for no spin.
    pub inertia: toml::Value,
    /// Fraction of the particles (types without count or fraction share the rest).
    #[serde(default)]
    pub fraction: Option<f64>,
    /// Exact number of particles of this type.
    #[serde(default)]
    pub count: Option<u64>,
}

/// `[[pairs]]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PairConfig {
    /// The two type names.
    pub types: [String; 2],
    /// The cutoff r_c (> 0).
    pub cutoff: f64,
    /// The conservative force.
    pub conservative: ConservativeConfig,
    /// Friction and noise.
    pub dissipation: DissipationConfig,
}

/// `conservative = { kind = ... }`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum ConservativeConfig {
    /// No conservative force.
    None,
    /// `F = a (1 - r/rc)`.
    Dpd {
        /// Repulsion a.
        a: f64,
    },
    /// `V = 2 p0 W(r) / (m n0²)`.
    Smoothed {
        /// Pressure p0.
        pressure: f64,
        /// Kernel name ("lucy").
        #[serde(default = "default_kernel")]
        kernel: String,
        /// n0 (default: the system's number density).
        #[serde(default)]
        number_density: Option<f64>,
    },
}

fn default_kernel() -> String {
    "lucy".into()
}

/// A noise amplitude `amplitude · w(r)`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AmplitudeConfig {
    /// The prefactor.
    pub amplitude: f64,
    /// Exponent of `(1 - r/rc)^s` (default 1).
    #[serde(default)]
    pub s: Option<f64>,
    /// A named weight instead ("lucy").
    #[serde(default)]
    pub weight: Option<String>,
}

/// `dissipation = { kind = ... }`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum DissipationConfig {
    /// No friction, no noise.
    None,
    /// Friction form: `γ_par w_par(r)`, `γ_perp w_perp(r)`.
    Friction {
        /// γ_par ≥ 0.
        gamma_par: f64,
        /// γ_perp ≥ 0.
        #[serde(default)]
        gamma_perp: f64,
        /// Exponent of w_par = (1 - r/rc)^s_par (default 2: standard DPD).
        #[serde(default)]
        s_par: Option<f64>,
        /// Exponent of w_perp (default 2).
        #[serde(default)]
        s_perp: Option<f64>,
        /// A named weight for w_par instead ("lucy").
        #[serde(default)]
        weight_par: Option<String>,
        /// A named weight for w_perp instead.
        #[serde(default)]
        weight_perp: Option<String>,
    },
    /// Noise-amplitude form (Español 1997).
    Noise {
        /// σ > 0.
        sigma: f64,
        /// Ã.
        a_tilde: AmplitudeConfig,
        /// B̃.
        b_tilde: AmplitudeConfig,
        /// C̃.
        c_tilde: AmplitudeConfig,
    },
    /// Smoothed-particle form.
    Smoothed {
        /// Shear viscosity η ≥ 0.
        eta: f64,
        /// Bulk viscosity ζ ≥ 0.
        #[serde(default)]
        zeta: f64,
        /// Kernel name ("lucy").
        #[serde(default = "default_kernel")]
        kernel: String,
        /// n0 (default: the system's number density).
        #[serde(default)]
        number_density: Option<f64>,
    },
}

/// `[integrator]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IntegratorConfig {
    /// "dpd-vv" or "pair-split".
    pub kind: String,
    /// dt > 0.
    pub timestep: f64,
    /// Groot–Warren λ (default 0.5).
    #[serde(default)]
    pub lambda: Option<f64>,
    /// "projected" (default) or "matrix".
    #[serde(default)]
    pub noise: Option<String>,
    /// Neighbour-list skin (default 0.3 × the largest cutoff).
    #[serde(default)]
    pub skin: Option<f64>,
    /// pair-split only: "symmetric" (default) or "before".
    #[serde(default)]
    pub order: Option<String>,
}

/// `[run]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Total steps.
    pub steps: u64,
    /// Steps before statistics start (default 0).
    #[serde(default)]
    pub equilibration: u64,
    /// Thermo interval (default 100).
    #[serde(default = "default_thermo")]
    pub thermo_every: u64,
    /// Trajectory interval (0: no trajectory; default 0).
    #[serde(default)]
    pub trajectory_every: u64,
    /// Checkpoint interval (default: 10 × thermo_every; the end of the run always).
    #[serde(default)]
    pub checkpoint_every: Option<u64>,
}

fn default_thermo() -> u64 {
    100
}

/// Everything a run needs, validated.
#[derive(Clone, Debug)]
pub struct Resolved {
    /// The model as stated.
    pub model_spec: ModelSpec,
    /// Box lengths (D of them).
    pub box_lengths: Vec<f64>,
    /// Periodic along each axis.
    pub periodic: [bool; 3],
    /// Particles of each type.
    pub counts: Vec<usize>,
    /// Numerical settings.
    pub settings: Settings,
}

impl Config {
    /// Parse and validate TOML text.
    pub fn parse(text: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError(format_toml_error(&e, text)))?;
        config.resolve()?;
        Ok(config)
    }

    /// This configuration as TOML text (what checkpoints store).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a parsed configuration serialises")
    }

    /// The checkpoint interval in steps.
    pub fn checkpoint_every(&self) -> u64 {
        self.run.checkpoint_every.unwrap_or(10 * self.run.thermo_every)
    }

    /// Validate everything and convert to core objects.
    pub fn resolve(&self) -> Result<Resolved, ConfigError> {
        if self.version != CONFIG_VERSION {
            return err(format!(
                "version = {}: this fpmd reads configuration version {CONFIG_VERSION} only",
                self.version
            ));
        }
        let s = &self.system;
        let d = s.dimension;
        if d != 2 && d != 3 {
            return err(format!("system.dimension = {d}: allowed values are 2 and 3"));
        }
        if s.box_lengths.len() != d {
            return err(format!(
                "system.box has {} entries: give one edge length per dimension ({d})",
                s.box_lengths.len()
            ));
        }
        for (k, &l) in s.box_lengths.iter().enumerate() {
            positive(&format!("system.box[{k}]"), l)?;
        }
        let periodic = boundary(&s.boundary, d)?;
        if !(s.kt >= 0.0 && s.kt.is_finite()) {
            return err(format!("system.kT = {}: must be a finite number ≥ 0", s.kt));
        }
        if s.seed >= 1 << 56 {
            return err(format!("system.seed = {}: must be below 2^56 = {}", s.seed, 1u64 << 56));
        }
        let volume: f64 = s.box_lengths.iter().product();
        let n = match (s.number_density, s.particles) {
            (Some(_), Some(_)) => {
                return err("system.number_density and system.particles are both given: give one of them")
            }
            (None, None) => return err("system: give either number_density or particles"),
            (Some(rho), None) => {
                positive("system.number_density", rho)?;
                (rho * volume).round() as u64
            }
            (None, Some(n)) => n,
        };
        if n == 0 {
            return err("system: the box holds no particles (number_density × volume rounds to 0)");
        }
        if n > u32::MAX as u64 - 1 {
            return err(format!(
                "system: {n} particles is more than the 2^32 - 1 that fpmd supports"
            ));
        }
        check_memory(n, d)?;
        let number_density = n as f64 / volume;

        if self.types.is_empty() {
            return err("no [[types]]: give at least one particle type");
        }
        let mut types = vec![];
        for (k, t) in self.types.iter().enumerate() {
            let key = format!("types[{k}] (\"{}\")", t.name);
            if t.name.is_empty() || t.name.contains(char::is_whitespace) {
                return err(format!(
                    "types[{k}].name = \"{}\": must be non-empty, without spaces",
                    t.name
                ));
            }
            if self.types[..k].iter().any(|o| o.name == t.name) {
                return err(format!("types[{k}].name = \"{}\": the name is used twice", t.name));
            }
            positive(&format!("{key}.mass"), t.mass)?;
            let inertia = match &t.inertia {
                toml::Value::Float(i) => {
                    positive(&format!("{key}.inertia"), *i)?;
                    Some(*i)
                }
                toml::Value::Integer(i) => {
                    positive(&format!("{key}.inertia"), *i as f64)?;
                    Some(*i as f64)
                }
                toml::Value::String(w) if w == "frozen" => None,
                other => {
                    return err(format!(
                        "{key}.inertia = {other}: give a positive number or \"frozen\" (no spin)"
                    ))
                }
            };
            types.push(ParticleType {
                name: t.name.clone(),
                mass: t.mass,
                inertia,
            });
        }
        let counts = type_counts(&self.types, n)?;

        let type_index = |name: &str, k: usize| -> Result<usize, ConfigError> {
            self.types.iter().position(|t| t.name == name).ok_or_else(|| {
                let names: Vec<&str> = self.types.iter().map(|t| t.name.as_str()).collect();
                ConfigError(format!(
                    "pairs[{k}].types names \"{name}\", which is not a type; the types are {names:?}"
                ))
            })
        };
        let skin_given = self.integrator.skin;
        let mut pairs = vec![];
        let mut max_cutoff: f64 = 0.0;
        for (k, p) in self.pairs.iter().enumerate() {
            let a = type_index(&p.types[0], k)?;
            let b = type_index(&p.types[1], k)?;
            let key = format!("pairs[{k}] ({}, {})", p.types[0], p.types[1]);
            positive(&format!("{key}.cutoff"), p.cutoff)?;
            max_cutoff = max_cutoff.max(p.cutoff);
            pairs.push(PairSpec {
                types: (a.min(b), a.max(b)),
                cutoff: p.cutoff,
                conservative: conservative(&p.conservative, &key)?,
                dissipation: dissipation(&p.dissipation, &key)?,
            });
        }
        let skin = match skin_given {
            Some(x) => {
                if !(x >= 0.0 && x.is_finite()) {
                    return err(format!("integrator.skin = {x}: must be a finite number ≥ 0"));
                }
                x
            }
            None => 0.3 * max_cutoff,
        };
        for k in 0..d {
            if periodic[k] {
                let half = 0.5 * s.box_lengths[k];
                if max_cutoff > half {
                    return err(format!(
                        "a cutoff of {max_cutoff} is longer than half the periodic box along {} \
                         (system.box[{k}] / 2 = {half}): make the box at least {} long",
                        axis(k),
                        2.0 * max_cutoff
                    ));
                }
                if max_cutoff + skin > half {
                    return err(format!(
                        "the cutoff {max_cutoff} plus the neighbour skin {skin} is longer than half the periodic \
                         box along {} (system.box[{k}] / 2 = {half}): enlarge the box or set a smaller integrator.skin",
                        axis(k)
                    ));
                }
            }
        }
        let model_spec = ModelSpec {
            dimension: d,
            kt: s.kt,
            number_density,
            types,
            pairs,
        };

        let ig = &self.integrator;
        positive("integrator.timestep", ig.timestep)?;
        let integrator = match ig.kind.as_str() {
            "dpd-vv" => {
                if ig.order.is_some() {
                    return err("integrator.order applies to kind = \"pair-split\" only");
                }
                let lambda = ig.lambda.unwrap_or(0.5);
                if !(0.0..=1.0).contains(&lambda) {
                    return err(format!(
                        "integrator.lambda = {lambda}: must be between 0 and 1 (0.5 is plain velocity Verlet)"
                    ));
                }
                Integrator::DpdVelocityVerlet { lambda }
            }
            "pair-split" => {
                if ig.lambda.is_some() {
                    return err("integrator.lambda applies to kind = \"dpd-vv\" only: pair-split needs no prediction");
                }
                let order = match ig.order.as_deref().unwrap_or("symmetric") {
                    "symmetric" => SplitOrder::Symmetric,
                    "before" => SplitOrder::Before,
                    other => {
                        return err(format!(
                            "integrator.order = \"{other}\": allowed are \"symmetric\" (half sweeps around the \
                             Verlet step, default) and \"before\" (one sweep before it)"
                        ))
                    }
                };
                Integrator::PairSplit { order }
            }
            other => {
                return err(format!(
                    "integrator.kind = \"{other}\": allowed are \"dpd-vv\" (Groot-Warren velocity Verlet) and \
                     \"pair-split\" (exact pairwise splitting of friction and noise)"
                ))
            }
        };
        let noise_form = match ig.noise.as_deref().unwrap_or("projected") {
            "projected" => NoiseForm::Projected,
            "matrix" => NoiseForm::Matrix,
            other => {
                return err(format!(
                    "integrator.noise = \"{other}\": allowed are \"projected\" (D normals per pair, default) \
                     and \"matrix\" (the paper's D×D Wiener matrix)"
                ))
            }
        };
        let r = &self.run;
        if r.thermo_every == 0 {
            return err("run.thermo_every = 0: must be at least 1");
        }
        if r.checkpoint_every == Some(0) {
            return err("run.checkpoint_every = 0: must be at least 1");
        }
        if r.equilibration > r.steps {
            return err(format!(
                "run.equilibration = {} is longer than run.steps = {}",
                r.equilibration, r.steps
            ));
        }
        // Resolving the model checks pair coverage and noise consistency.
        fpmd_core::model::Model::new(&model_spec).map_err(|e| ConfigError(e.0))?;
        Ok(Resolved {
            model_spec,
            box_lengths: s.box_lengths.clone(),
            periodic,
            counts,
            settings: Settings {
                timestep: ig.timestep,
                integrator,
                noise_form,
                seed: s.seed,
                skin,
            },
        })
    }
}

fn axis(k: usize) -> &'static str {
    ["x", "y", "z"][k]
}

fn positive(key: &str, x: f64) -> Result<(), ConfigError> {
    if x > 0.0 && x.is_finite() {
        Ok(())
    } else {
        err(format!("{key} = {x}: must be a finite number > 0"))
    }
}

fn non_negative(key: &str, x: f64) -> Result<(), ConfigError> {
    if x >= 0.0 && x.is_finite() {
        Ok(())
    } else {
        err(format!("{key} = {x}: must be a finite number ≥ 0"))
    }
}

fn boundary(b: &Option<toml::Value>, d: usize) -> Result<[bool; 3], ConfigError> {
    let word = |w: &str| match w {
        "periodic" => Ok(true),
        "open" => Ok(false),
        other => err(format!(
            "system.boundary: \"{other}\" is not a boundary; allowed are \"periodic\" and \"open\""
        )),
    };
    let mut out = [true; 3];
    match b {
        None => {}
        Some(toml::Value::String(w)) => {
            let p = word(w)?;
            out = [p; 3];
        }
        Some(toml::Value::Array(v)) if v.len() == d => {
            for (k, w) in v.iter().enumerate() {
                match w {
                    toml::Value::String(w) => out[k] = word(w)?,
                    other => {
                        return err(format!(
                            "system.boundary[{k}] = {other}: must be \"periodic\" or \"open\""
                        ))
                    }
                }
            }
        }
        Some(other) => {
            return err(format!(
                "system.boundary = {other}: give \"periodic\", \"open\", or an array of those with one entry \
                 per dimension ({d})"
            ))
        }
    }
    Ok(out)
}

fn type_counts(types: &[TypeConfig], n: u64) -> Result<Vec<usize>, ConfigError> {
    if types.len() == 1 {
        let t = &types[0];
        if let Some(c) = t.count {
            if c != n {
                return err(format!(
                    "types[0].count = {c} differs from the {n} particles of [system]"
                ));
            }
        }
        return Ok(vec![n as usize]);
    }
    let mut counts = vec![None; types.len()];
    let mut assigned = 0u64;
    for (k, t) in types.iter().enumerate() {
        match (t.count, t.fraction) {
            (Some(_), Some(_)) => return err(format!("types[{k}]: give count or fraction, not both")),
            (Some(c), None) => counts[k] = Some(c),
            (None, Some(f)) => {
                if !(0.0..=1.0).contains(&f) {
                    return err(format!("types[{k}].fraction = {f}: must be between 0 and 1"));
                }
                counts[k] = Some((f * n as f64).round() as u64)
            }
            (None, None) => {}
        }
        assigned += counts[k].unwrap_or(0);
    }
    if assigned > n {
        return err(format!(
            "[[types]] counts and fractions add up to {assigned} particles, more than the {n} of [system]"
        ));
    }
    let free: Vec<usize> = (0..types.len()).filter(|&k| counts[k].is_none()).collect();
    if free.is_empty() {
        if assigned != n {
            return err(format!(
                "[[types]] counts and fractions add up to {assigned} particles, not the {n} of [system]; \
                 leave one type without count or fraction to take the rest"
            ));
        }
    } else {
        let rest = n - assigned;
        for (m, &k) in free.iter().enumerate() {
            let share = rest / free.len() as u64 + u64::from((m as u64) < rest % free.len() as u64);
            counts[k] = Some(share);
        }
    }
    Ok(counts.into_iter().map(|c| c.unwrap() as usize).collect())
}

fn weight(s: Option<f64>, name: &Option<String>, key: &str, default_s: f64) -> Result<Weight, ConfigError> {
    match (s, name) {
        (Some(_), Some(_)) => err(format!("{key}: give the exponent s or a named weight, not both")),
        (None, Some(n)) => named_weight(n, key),
        (s, None) => {
            let s = s.unwrap_or(default_s);
            non_negative(key, s)?;
            Ok(Weight::Power { s })
        }
    }
}

fn named_weight(n: &str, key: &str) -> Result<Weight, ConfigError> {
    match n {
        "lucy" => Ok(Weight::Lucy),
        other => err(format!(
            "{key}: \"{other}\" is not a known weight; allowed are \"lucy\" or an exponent s for (1 - r/rc)^s"
        )),
    }
}

fn conservative(c: &ConservativeConfig, key: &str) -> Result<Conservative, ConfigError> {
    Ok(match c {
        ConservativeConfig::None => Conservative::None,
        ConservativeConfig::Dpd { a } => {
            if !a.is_finite() {
                return err(format!("{key}.conservative.a = {a}: must be finite"));
            }
            Conservative::Dpd { a: *a }
        }
        ConservativeConfig::Smoothed {
            pressure,
            kernel,
            number_density,
        } => {
            non_negative(&format!("{key}.conservative.pressure"), *pressure)?;
            if let Some(n) = number_density {
                positive(&format!("{key}.conservative.number_density"), *n)?;
            }
            Conservative::Smoothed {
                pressure: *pressure,
                kernel: named_weight(kernel, &format!("{key}.conservative.kernel"))?,
                number_density: *number_density,
            }
        }
    })
}

fn dissipation(c: &DissipationConfig, key: &str) -> Result<Dissipation, ConfigError> {
    Ok(match c {
        DissipationConfig::None => Dissipation::None,
        DissipationConfig::Friction {
            gamma_par,
            gamma_perp,
            s_par,
            s_perp,
            weight_par,
            weight_perp,
        } => {
            non_negative(&format!("{key}.dissipation.gamma_par"), *gamma_par)?;
            non_negative(&format!("{key}.dissipation.gamma_perp"), *gamma_perp)?;
            Dissipation::Friction {
                gamma_par: *gamma_par,
                gamma_perp: *gamma_perp,
                weight_par: weight(*s_par, weight_par, &format!("{key}.dissipation.s_par"), 2.0)?,
                weight_perp: weight(*s_perp, weight_perp, &format!("{key}.dissipation.s_perp"), 2.0)?,
            }
        }
        DissipationConfig::Noise {
            sigma,
            a_tilde,
            b_tilde,
            c_tilde,
        } => {
            positive(&format!("{key}.dissipation.sigma"), *sigma)?;
            let amp = |a: &AmplitudeConfig, name: &str| -> Result<Amplitude, ConfigError> {
                let k = format!("{key}.dissipation.{name}");
                if !a.amplitude.is_finite() {
                    return err(format!("{k}.amplitude = {}: must be finite", a.amplitude));
                }
                Ok(Amplitude {
                    amplitude: a.amplitude,
                    weight: weight(a.s, &a.weight, &format!("{k}.s"), 1.0)?,
                })
            };
            Dissipation::NoiseAmplitudes {
                sigma: *sigma,
                a_tilde: amp(a_tilde, "a_tilde")?,
                b_tilde: amp(b_tilde, "b_tilde")?,
                c_tilde: amp(c_tilde, "c_tilde")?,
            }
        }
        DissipationConfig::Smoothed {
            eta,
            zeta,
            kernel,
            number_density,
        } => {
            non_negative(&format!("{key}.dissipation.eta"), *eta)?;
            non_negative(&format!("{key}.dissipation.zeta"), *zeta)?;
            if let Some(n) = number_density {
                positive(&format!("{key}.dissipation.number_density"), *n)?;
            }
            Dissipation::Smoothed {
                eta: *eta,
                zeta: *zeta,
                kernel: named_weight(kernel, &format!("{key}.dissipation.kernel"))?,
                number_density: *number_density,
            }
        }
    })
}

/// Refuse systems whose state would not fit in the memory available now.
fn check_memory(n: u64, d: usize) -> Result<(), ConfigError> {
    // State, forces, neighbour reference and a full Verlet list of ~40 neighbours.
    let per_particle = (9 * d * 8 + 3 * 8 + 12 + 40 * 4 + 16) as u64;
    let need = n.saturating_mul(per_particle);
    if let Some(avail) = available_memory() {
        if need > avail {
            return err(format!(
                "system: {n} particles need about {:.1} GiB, more than the {:.1} GiB of memory available; \
                 use a smaller box or number_density",
                need as f64 / (1u64 << 30) as f64,
                avail as f64 / (1u64 << 30) as f64
            ));
        }
    }
    Ok(())
}

fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A TOML error as one line: what is wrong and where.
fn format_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |k| k + 1) + 1;
            let snippet = text.lines().nth(line - 1).unwrap_or("").trim();
            format!("line {line}, column {column}: {msg} (in `{snippet}`)")
        }
        None => msg,
    }
}
