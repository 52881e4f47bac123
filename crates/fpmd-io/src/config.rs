//! The versioned TOML configuration of a run, and its validation.
//!
//! Parsing is strict: unknown keys are errors, every value is checked, and every
//! message names the key and what is allowed. [`Config::parse`] returns a [`Config`];
//! [`Config::resolve`] checks it as a whole (the model, the box, the memory it needs,
//! the measurements) and gives the [`Resolved`] run: the model specification, box,
//! particle counts, numerical settings, flow and measurement plan that the core and
//! [`crate::setup`] take. docs/configuration.md documents every key.

use fpmd_core::integrate::{Integrator, SplitOrder};
use fpmd_core::model::{Amplitude, Conservative, Dissipation, ModelSpec, NoiseForm, PairSpec, ParticleType, Weight};
use fpmd_core::simulation::Settings;
use serde::{Deserialize, Serialize};

pub mod analysis;
pub mod bodies;
pub mod polymers;
pub mod walls;
pub use crate::initial::{InitialConfig, InitialPlan};
pub use analysis::{AnalysisConfig, AnalysisPlan};
pub use bodies::{BodyConfig, BodyContactConfig};
pub use polymers::{AngleTypeConfig, BondTypeConfig, ChainConfig, PolymerPlan};
pub use walls::WallConfig;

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
    /// Solid walls (optional).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub walls: Vec<WallConfig>,
    /// Rigid bodies (optional).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bodies: Vec<BodyConfig>,
    /// The repulsion between bodies, and between a body and a wall (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub body_contact: Option<BodyContactConfig>,
    /// The integrator.
    pub integrator: IntegratorConfig,
    /// Driving: shear, body forces, Poiseuille (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow: Option<FlowConfig>,
    /// Measurements during the production part of the run (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analysis: Option<AnalysisConfig>,
    /// Run length and output intervals.
    pub run: RunConfig,
    /// Where the particles come from (optional; default: at random).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<InitialConfig>,
    /// Bond potentials (optional; [`polymers`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bond_types: Vec<BondTypeConfig>,
    /// Angle potentials (optional; [`polymers`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub angle_types: Vec<AngleTypeConfig>,
    /// Generated linear chains (optional; [`polymers`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub chains: Vec<ChainConfig>,
}

/// `[flow]`: what drives the fluid out of equilibrium.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FlowConfig {
    /// Lees–Edwards shear rate γ̇: flow along x, gradient along y (`v_x = γ̇ y`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shear_rate: Option<f64>,
    /// Periodic Poiseuille flow: a force `+g x̂` on every particle with y < L_y/2 and
    /// `-g x̂` on the others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub poiseuille_force: Option<f64>,
    /// Constant body forces, per type.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub body_force: Vec<BodyForceConfig>,
}

/// `[[flow.body_force]]`: a constant force on every particle of some types.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyForceConfig {
    /// The force on each particle, one component per dimension.
    pub force: Vec<f64>,
    /// The types it acts on (default: all).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub types: Option<Vec<String>>,
}

/// The resolved driving.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Flow {
    /// Lees–Edwards shear rate (0: none).
    pub shear_rate: f64,
    /// Poiseuille force g (0: none).
    pub poiseuille_force: f64,
    /// The body force on a particle of each type (D components; empty: none).
    pub body_force: Vec<Vec<f64>>,
}

/// `[system]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    /// 2 or 3.
    pub dimension: usize,
    /// Edge lengths, one per dimension (may be left out when `[initial]` reads a
    /// file: then the file's, filled in by [`crate::initial::complete`]).
    #[serde(rename = "box", default, skip_serializing_if = "Vec::is_empty")]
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
    #[serde(deserialize_with = "two_type_names")]
    pub types: [String; 2],
    /// The cutoff r_c (> 0).
    pub cutoff: f64,
    /// The conservative force.
    pub conservative: ConservativeConfig,
    /// Friction and noise.
    pub dissipation: DissipationConfig,
}

/// `types = ["a", "b"]` of a pair: exactly two names (serde's `[String; 2]` would
/// ignore any further ones).
fn two_type_names<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[String; 2], D::Error> {
    let names = Vec::<String>::deserialize(d)?;
    let n = names.len();
    <[String; 2]>::try_from(names)
        .map_err(|_| serde::de::Error::invalid_length(n, &"two type names, as in [\"a\", \"b\"]"))
}

/// `conservative = { kind = ... }`.
///
/// Deserialized through the private `ConservativeDe`, which holds the defaults and
/// refuses unknown keys (the module `tagged` says why this is not serde's internally
/// tagged form).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase")]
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
        kernel: String,
        /// n0 (default: the system's number density).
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
///
/// Deserialized through the private `DissipationDe`, which holds the defaults and
/// refuses unknown keys (the module `tagged` says why this is not serde's internally
/// tagged form).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum DissipationConfig {
    /// No friction, no noise.
    None,
    /// Friction form: `γ_par w_par(r)`, `γ_perp w_perp(r)`.
    Friction {
        /// γ_par ≥ 0.
        gamma_par: f64,
        /// γ_perp ≥ 0.
        gamma_perp: f64,
        /// Exponent of w_par = (1 - r/rc)^s_par (default 2: standard DPD).
        s_par: Option<f64>,
        /// Exponent of w_perp (default 2).
        s_perp: Option<f64>,
        /// A named weight for w_par instead ("lucy").
        weight_par: Option<String>,
        /// A named weight for w_perp instead.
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
        zeta: f64,
        /// Kernel name ("lucy").
        kernel: String,
        /// n0 (default: the system's number density).
        number_density: Option<f64>,
    },
}

/// How `conservative` tables deserialize: the keys of each kind and their defaults.
/// With `remote`, serde builds [`ConservativeConfig`] directly and checks at compile
/// time that these variants and fields are the same as its own.
#[derive(Deserialize)]
#[serde(remote = "ConservativeConfig", rename_all = "lowercase", deny_unknown_fields)]
enum ConservativeDe {
    None,
    Dpd {
        a: f64,
    },
    Smoothed {
        pressure: f64,
        #[serde(default = "default_kernel")]
        kernel: String,
        #[serde(default)]
        number_density: Option<f64>,
    },
}

/// How `dissipation` tables deserialize (see [`ConservativeDe`]).
#[derive(Deserialize)]
#[serde(remote = "DissipationConfig", rename_all = "lowercase", deny_unknown_fields)]
enum DissipationDe {
    None,
    Friction {
        gamma_par: f64,
        #[serde(default)]
        gamma_perp: f64,
        #[serde(default)]
        s_par: Option<f64>,
        #[serde(default)]
        s_perp: Option<f64>,
        #[serde(default)]
        weight_par: Option<String>,
        #[serde(default)]
        weight_perp: Option<String>,
    },
    Noise {
        sigma: f64,
        a_tilde: AmplitudeConfig,
        b_tilde: AmplitudeConfig,
        c_tilde: AmplitudeConfig,
    },
    Smoothed {
        eta: f64,
        #[serde(default)]
        zeta: f64,
        #[serde(default = "default_kernel")]
        kernel: String,
        #[serde(default)]
        number_density: Option<f64>,
    },
}

impl tagged::Tagged for ConservativeConfig {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        ConservativeDe::deserialize(d)
    }
}

impl tagged::Tagged for DissipationConfig {
    fn read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        DissipationDe::deserialize(d)
    }
}

impl<'de> Deserialize<'de> for ConservativeConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_map(tagged::Visitor(std::marker::PhantomData))
    }
}

impl<'de> Deserialize<'de> for DissipationConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_map(tagged::Visitor(std::marker::PhantomData))
    }
}

/// Tables tagged by their `kind` key, read without losing where an error is.
///
/// serde's internally tagged enums (`#[serde(tag = "kind")]`) buffer the whole table
/// first, since the tag may come last, and read the variant's fields from the buffer:
/// an error in a field then carries neither the field's name nor its place, e.g.
/// `gamma_par = "4.5"` gave `invalid type: string "4.5", expected f64` located at the
/// whole `dissipation = { ... }`. Here, when `kind` is the first key (as in every
/// example, and in what [`Config::to_toml`] writes), the other keys are read straight
/// from the TOML table as the fields of an externally tagged variant, so every error
/// keeps its exact place and [`format_toml_error`] names the key. When `kind` comes
/// later, the table is buffered and the errors name their key in the message.
mod tagged {
    use serde::de::value::StringDeserializer;
    use serde::de::{self, DeserializeSeed, Deserializer, MapAccess, Unexpected};
    use std::fmt;
    use std::marker::PhantomData;

    /// An enum stated as a table with a `kind` key.
    pub(super) trait Tagged: Sized {
        /// Read it from an externally tagged enum (`ConservativeDe::deserialize`, ...).
        fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
    }

    /// Reads a table with a `kind` key into `T`.
    pub(super) struct Visitor<T>(pub(super) PhantomData<T>);

    impl<'de, T: Tagged> de::Visitor<'de> for Visitor<T> {
        type Value = T;

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            f.write_str("a table with a `kind` key")
        }

        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<T, A::Error> {
            let Some(first) = map.next_key::<String>()? else {
                return Err(de::Error::missing_field("kind"));
            };
            if first == "kind" {
                let kind: String = map.next_value()?;
                return T::read(Variant { kind, fields: map });
            }
            let mut entries = vec![(first, map.next_value::<toml::Value>()?)];
            while let Some(entry) = map.next_entry::<String, toml::Value>()? {
                entries.push(entry);
            }
            let Some(at) = entries.iter().position(|(k, _)| k == "kind") else {
                return Err(de::Error::missing_field("kind"));
            };
            let kind = match entries.remove(at).1 {
                toml::Value::String(kind) => kind,
                other => {
                    return Err(de::Error::custom(format!(
                        "kind: invalid type: {}, expected a string",
                        other.type_str()
                    )))
                }
            };
            let fields = Buffered {
                entries: entries.into_iter(),
                value: None,
                error: PhantomData::<A::Error>,
            };
            T::read(Variant { kind, fields })
        }
    }

    /// An externally tagged enum: the variant named `kind`, its fields in `fields`.
    struct Variant<M> {
        kind: String,
        fields: M,
    }

    impl<'de, M: MapAccess<'de>> Deserializer<'de> for Variant<M> {
        type Error = M::Error;

        fn deserialize_any<V: de::Visitor<'de>>(self, visitor: V) -> Result<V::Value, M::Error> {
            visitor.visit_enum(self)
        }

        serde::forward_to_deserialize_any! {
            bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
            bytes byte_buf option unit unit_struct newtype_struct seq tuple
            tuple_struct map struct enum identifier ignored_any
        }
    }

    impl<'de, M: MapAccess<'de>> de::EnumAccess<'de> for Variant<M> {
        type Error = M::Error;
        type Variant = Fields<M>;

        fn variant_seed<S: DeserializeSeed<'de>>(self, seed: S) -> Result<(S::Value, Fields<M>), M::Error> {
            let variant = seed.deserialize(StringDeserializer::<M::Error>::new(self.kind))?;
            Ok((variant, Fields(self.fields)))
        }
    }

    /// The keys of a table after its `kind`.
    struct Fields<M>(M);

    impl<'de, M: MapAccess<'de>> de::VariantAccess<'de> for Fields<M> {
        type Error = M::Error;

        fn unit_variant(mut self) -> Result<(), M::Error> {
            match self.0.next_key::<String>()? {
                Some(key) => Err(de::Error::unknown_field(&key, &[])),
                None => Ok(()),
            }
        }

        fn newtype_variant_seed<S: DeserializeSeed<'de>>(self, _: S) -> Result<S::Value, M::Error> {
            Err(de::Error::invalid_type(Unexpected::StructVariant, &"a newtype variant"))
        }

        fn tuple_variant<V: de::Visitor<'de>>(self, _: usize, _: V) -> Result<V::Value, M::Error> {
            Err(de::Error::invalid_type(Unexpected::StructVariant, &"a tuple variant"))
        }

        fn struct_variant<V: de::Visitor<'de>>(
            self,
            _: &'static [&'static str],
            visitor: V,
        ) -> Result<V::Value, M::Error> {
            visitor.visit_map(self.0)
        }
    }

    /// A buffered table, whose errors name their key.
    struct Buffered<E> {
        entries: std::vec::IntoIter<(String, toml::Value)>,
        value: Option<(String, toml::Value)>,
        error: PhantomData<E>,
    }

    impl<'de, E: de::Error> MapAccess<'de> for Buffered<E> {
        type Error = E;

        fn next_key_seed<K: DeserializeSeed<'de>>(&mut self, seed: K) -> Result<Option<K::Value>, E> {
            let Some((key, value)) = self.entries.next() else {
                return Ok(None);
            };
            let k = seed.deserialize(StringDeserializer::<E>::new(key.clone()))?;
            self.value = Some((key, value));
            Ok(Some(k))
        }

        fn next_value_seed<V: DeserializeSeed<'de>>(&mut self, seed: V) -> Result<V::Value, E> {
            let Some((key, value)) = self.value.take() else {
                return Err(de::Error::custom("a value without its key"));
            };
            seed.deserialize(value).map_err(|e| de::Error::custom(keyed(&key, &e)))
        }
    }

    /// `key.inner: message` for an error from a `toml::Value` under `key` (toml names
    /// the keys below `key`, if any, in a last line "in `inner`").
    fn keyed(key: &str, e: &toml::de::Error) -> String {
        let text = e.to_string();
        match text.trim_end().rsplit_once("\nin `") {
            Some((message, inner)) => format!("{key}.{}: {}", inner.trim_end_matches('`'), message.trim()),
            None => format!("{key}: {}", e.message().trim()),
        }
    }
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
    /// A key of `NoiseForm::ALL`: "projected" (default) or "matrix".
    #[serde(default)]
    pub noise: Option<String>,
    /// Accepted for fpmd 0.1 files and ignored, with a warning (there is no Verlet
    /// list since 0.2).
    #[serde(default)]
    pub skin: Option<f64>,
    /// pair-split only: "symmetric" (default), "before" or "middle".
    #[serde(default)]
    pub order: Option<String>,
    /// pair-split only: velocity-Verlet sub-steps of the conservative force per step.
    #[serde(default)]
    pub substeps: Option<u32>,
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
    /// Under MPI, the grid of ranks along each axis (default: chosen for the least
    /// communication; `--rank-grid` overrides it). Results do not depend on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rank_grid: Option<Vec<usize>>,
    /// The trajectory's format: "xyz" (extended XYZ, `trajectory.xyz`, default) or
    /// "gsd" (HOOMD's GSD, `trajectory.gsd`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory_format: Option<String>,
    /// Write the final state as a LAMMPS data file, `final.data` (default false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_data: Option<bool>,
}

/// The trajectory formats.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TrajectoryFormat {
    /// Extended XYZ.
    #[default]
    Xyz,
    /// GSD, HOOMD schema.
    Gsd,
}

impl RunConfig {
    /// The trajectory's format (checked by [`Config::resolve`]).
    pub fn trajectory_format(&self) -> TrajectoryFormat {
        match self.trajectory_format.as_deref() {
            Some("gsd") => TrajectoryFormat::Gsd,
            _ => TrajectoryFormat::Xyz,
        }
    }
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
    /// The driving.
    pub flow: Flow,
    /// What to measure (`None`: no `[analysis]` section).
    pub analysis: Option<AnalysisPlan>,
    /// Things the user should know that do not stop the run.
    pub warnings: Vec<String>,
    /// Where the particles come from.
    pub initial: InitialPlan,
    /// The walls (empty: none).
    pub walls: Vec<fpmd_core::walls::WallSpec>,
    /// The rigid bodies (empty: none).
    pub bodies: Vec<bodies::BodyPlan>,
    /// The repulsion between bodies (`None`: none).
    pub body_repulsion: Option<fpmd_core::bodies::Repulsion>,
    /// The bonds (`None`: no `[[bond_types]]`).
    pub polymers: Option<PolymerPlan>,
}

impl Config {
    /// Parse and validate TOML text.
    pub fn parse(text: &str) -> Result<Config, ConfigError> {
        Self::parse_with_initial(text, None)
    }

    /// [`Config::parse`], with `initial` (where given) in place of the text's
    /// `[initial]`, before the configuration is checked.
    pub fn parse_with_initial(text: &str, initial: Option<InitialConfig>) -> Result<Config, ConfigError> {
        let mut config: Config = toml::from_str(text).map_err(|e| ConfigError(format_toml_error(&e, text)))?;
        if initial.is_some() {
            config.initial = initial;
        }
        config.checked()
    }

    /// The configuration, once checked. A box or count left to the `[initial]` file is
    /// known once the file is read (`crate::initial::complete`); until then only
    /// `[initial]` itself is checked.
    fn checked(self) -> Result<Config, ConfigError> {
        if self.awaits_file() {
            if let Some(i) = &self.initial {
                i.resolve(&self.types, self.system.dimension)?;
            }
            return Ok(self);
        }
        self.resolve()?;
        Ok(self)
    }

    /// A configuration given as a value (Python's `from_dict`) rather than as text: an
    /// error names the key path (`system.temperature`), as the value has no lines.
    pub fn from_value(value: toml::Value) -> Result<Config, ConfigError> {
        let config: Config = serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let msg = e.inner().to_string().trim().replace('\n', " ");
            ConfigError(match path.as_str() {
                "." | "" => format!("{msg} at the top level of the configuration"),
                p => format!("{p}: {msg}"),
            })
        })?;
        config.checked()
    }

    /// Whether `[system]` leaves the box or the particle count to `[initial]`'s file.
    pub fn awaits_file(&self) -> bool {
        let s = &self.system;
        let from_file = self.initial.as_ref().is_some_and(|i| i.file.is_some());
        from_file && (s.box_lengths.is_empty() || (s.particles.is_none() && s.number_density.is_none()))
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
        let initial = match &self.initial {
            Some(i) => i.resolve(&self.types, d)?,
            None => InitialPlan::Random,
        };
        if s.box_lengths.is_empty() {
            return err(match initial {
                InitialPlan::File(_) => {
                    "system.box is left to the [initial] file, which has not been read yet \
                                         (fpmd run reads it; elsewhere give system.box)"
                }
                InitialPlan::Random | InitialPlan::Generated(_) => {
                    "system.box is missing: give one edge length per dimension, or read a \
                                        state with its box from a file ([initial] file = ...)"
                }
            });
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
        // The volume the fluid fills (inside a pipe, if there is one; outside the
        // spheres among the bodies).
        let volume = walls::fluid_volume(&self.walls, &s.box_lengths) - bodies::sphere_volume(&self.bodies, d);
        if volume <= 0.0 {
            return err("[[bodies]]: the spheres fill the whole box, leaving no room for the fluid");
        }
        let n = match (s.number_density, s.particles) {
            (Some(_), Some(_)) => {
                return err("system.number_density and system.particles are both given: give one of them")
            }
            (None, None) if matches!(initial, InitialPlan::File(_)) => {
                return err(
                    "system leaves the particle count to the [initial] file, which has not been read yet (fpmd \
                     run reads it; elsewhere give system.particles)",
                )
            }
            (None, None) => return err("system: give either number_density or particles"),
            (Some(rho), None) => {
                positive("system.number_density", rho)?;
                (rho * volume).round() as u64
            }
            (None, Some(n)) => n,
        };
        let fewer = if s.particles.is_some() {
            "fewer system.particles"
        } else {
            "a smaller box or system.number_density"
        };
        if n == 0 {
            return match s.number_density {
                Some(rho) => err(format!(
                    "system: the box holds no particles (number_density × volume = {} rounds to 0)",
                    rho * volume
                )),
                None => err("system.particles = 0: must be at least 1"),
            };
        }
        // Before anything is allocated for the particles.
        check_memory(n, d, fewer)?;
        if n > u32::MAX as u64 - 1 {
            return err(format!(
                "system: {n} particles are more than the {} (2^32 - 2) that fpmd supports, and would need about \
                 {:.1} GiB of memory; use {fewer}",
                u32::MAX - 1,
                memory_need(n, d) as f64 / (1u64 << 30) as f64
            ));
        }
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
        let mut warnings = vec![];
        if self.integrator.skin.is_some() {
            warnings.push(
                "integrator.skin has no effect since fpmd 0.2 (forces come from a cell list rebuilt at every \
                 evaluation, with no Verlet list); the key can be removed"
                    .to_string(),
            );
        }
        let mut pairs = vec![];
        let mut max_cutoff: f64 = 0.0;
        let mut longest = String::new();
        for (k, p) in self.pairs.iter().enumerate() {
            let a = type_index(&p.types[0], k)?;
            let b = type_index(&p.types[1], k)?;
            let key = format!("pairs[{k}] ({}, {})", p.types[0], p.types[1]);
            if let Some(j) = pairs.iter().position(|q: &PairSpec| q.types == (a.min(b), a.max(b))) {
                return err(format!(
                    "{key}: this pair of types is given twice in [[pairs]], first as pairs[{j}]"
                ));
            }
            positive(&format!("{key}.cutoff"), p.cutoff)?;
            if p.cutoff > max_cutoff {
                max_cutoff = p.cutoff;
                longest = format!("{key}.cutoff");
            }
            pairs.push(PairSpec {
                types: (a.min(b), a.max(b)),
                cutoff: p.cutoff,
                conservative: conservative(&p.conservative, &key)?,
                dissipation: dissipation(&p.dissipation, &key)?,
            });
        }
        for (k, (&wraps, &length)) in periodic.iter().zip(&s.box_lengths).enumerate() {
            if wraps {
                let half = 0.5 * length;
                if max_cutoff > half {
                    return err(format!(
                        "{longest} = {max_cutoff} is longer than half the periodic box along {} \
                         (system.box[{k}] / 2 = {half}): make the box at least {} long",
                        axis(k),
                        2.0 * max_cutoff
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
                if ig.substeps.is_some() {
                    return err("integrator.substeps applies to kind = \"pair-split\" only");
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
                    "middle" => SplitOrder::Middle,
                    other => {
                        return err(format!(
                            "integrator.order = \"{other}\": allowed are \"symmetric\" (half sweeps around the \
                             Verlet step, default), \"before\" (one sweep before it) and \"middle\" (one sweep at mid-step, \
                             BAOAB-like)"
                        ))
                    }
                };
                let substeps = ig.substeps.unwrap_or(1);
                if substeps == 0 || substeps > 64 {
                    return err(format!("integrator.substeps = {substeps}: must be between 1 and 64"));
                }
                if substeps > 1 && order == SplitOrder::Middle {
                    return err("integrator.substeps > 1 needs order = \"symmetric\" or \"before\"");
                }
                Integrator::PairSplit { order, substeps }
            }
            other => {
                return err(format!(
                    "integrator.kind = \"{other}\": allowed are \"dpd-vv\" (Groot-Warren velocity Verlet) and \
                     \"pair-split\" (exact pairwise splitting of friction and noise)"
                ))
            }
        };
        let noise_form = match ig.noise.as_deref().map(|k| (k, NoiseForm::from_key(k))) {
            None => NoiseForm::Projected,
            Some((key, Some(form))) if !form.pair_split() && matches!(integrator, Integrator::PairSplit { .. }) => {
                return err(format!(
                    "integrator.noise = \"{key}\" applies to kind = \"dpd-vv\" only: the pair-split integrator \
                     draws the noise of its exact update along and across r_ij (the projected form, which has the \
                     same law); leave integrator.noise out or set it to \"projected\""
                ))
            }
            Some((_, Some(form))) => form,
            Some((other, None)) => {
                let allowed: Vec<String> = NoiseForm::ALL
                    .iter()
                    .map(|(_, key, what)| format!("\"{key}\" ({what})"))
                    .collect();
                return err(format!(
                    "integrator.noise = \"{other}\": allowed are {}",
                    allowed.join(" and ")
                ));
            }
        };
        let r = &self.run;
        if r.thermo_every == 0 {
            return err("run.thermo_every = 0: must be at least 1");
        }
        if r.checkpoint_every == Some(0) {
            return err("run.checkpoint_every = 0: must be at least 1");
        }
        if let Some(g) = &r.rank_grid {
            if g.len() != d || g.contains(&0) {
                return err(format!(
                    "run.rank_grid = {g:?}: give the number of MPI ranks along each of the {d} axes, each at least 1"
                ));
            }
        }
        match r.trajectory_format.as_deref() {
            None | Some("xyz") | Some("gsd") => {}
            Some(other) => {
                return err(format!(
                    "run.trajectory_format = \"{other}\": allowed are \"xyz\" (extended XYZ, default) and \"gsd\" \
                     (HOOMD's GSD)"
                ))
            }
        }
        if r.equilibration > r.steps {
            return err(format!(
                "run.equilibration = {} is longer than run.steps = {}",
                r.equilibration, r.steps
            ));
        }
        let flow = self.resolve_flow(d, &periodic, max_cutoff)?;
        let cutoffs: Vec<(usize, usize, f64)> = model_spec
            .pairs
            .iter()
            .map(|p| (p.types.0, p.types.1, p.cutoff))
            .collect();
        let initial_kind = match initial {
            InitialPlan::Random => "random",
            InitialPlan::Generated(_) => "generated",
            InitialPlan::File(_) => "file",
        };
        let walls = walls::resolve(
            &self.walls,
            &walls::Context {
                dimension: d,
                box_lengths: &s.box_lengths,
                periodic: &periodic,
                types: &self.types,
                counts: &counts,
                cutoffs: &cutoffs,
                sheared: flow.shear_rate != 0.0,
                initial_kind,
            },
        )?;
        let (bodies, body_repulsion) = bodies::resolve(
            &self.bodies,
            self.body_contact.as_ref(),
            &bodies::Context {
                dimension: d,
                box_lengths: &s.box_lengths,
                periodic: &periodic,
                types: &self.types,
                counts: &counts,
                cutoffs: &cutoffs,
                walls: &walls,
                number_density,
                sheared: flow.shear_rate != 0.0,
                initial_kind,
            },
        )?;
        let type_names: Vec<String> = self.types.iter().map(|t| t.name.clone()).collect();
        let polymers = polymers::resolve(
            &self.bond_types,
            &self.angle_types,
            &self.chains,
            &polymers::Context {
                dimension: d,
                kt: s.kt,
                types: &type_names,
                counts: &counts,
                box_lengths: &s.box_lengths,
                periodic: &periodic,
                initial: &initial,
            },
        )?;
        if polymers.is_some() && !bodies.is_empty() {
            return err(
                "[[chains]] or bonds with [[bodies]]: bonded chains around bodies are not supported yet (a chain's \
                 random walk does not avoid them)",
            );
        }
        if polymers.is_some() && !walls.is_empty() {
            return err(
                "[[chains]] or bonds with [[walls]]: bonded chains between walls are not supported yet (a chain's \
                 random walk does not avoid the walls); run chains in a periodic box, or walls without bonds",
            );
        }
        let analysis = match &self.analysis {
            None => None,
            Some(a) => {
                let context = analysis::Context {
                    dimension: d,
                    box_lengths: &s.box_lengths,
                    periodic: &periodic,
                    flow: &flow,
                    kt: s.kt,
                    types: self.types.len(),
                    production: r.steps - r.equilibration,
                    bond_reach: polymers.as_ref().map(|p| p.histogram_reach(s.kt)),
                    free_bodies: bodies.iter().filter(|b| !b.fixed).count(),
                };
                Some(a.resolve(&context, &mut warnings)?)
            }
        };
        if let Some(plan) = &analysis {
            check_memory_with(n, d, fewer, &plan.memory_bytes(n as usize, d))?;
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
            },
            flow,
            analysis,
            warnings,
            initial,
            walls,
            bodies,
            body_repulsion,
            polymers,
        })
    }
}

impl Config {
    fn resolve_flow(&self, d: usize, periodic: &[bool; 3], max_cutoff: f64) -> Result<Flow, ConfigError> {
        let mut flow = Flow::default();
        let Some(f) = &self.flow else { return Ok(flow) };
        if let Some(rate) = f.shear_rate {
            if !rate.is_finite() {
                return err(format!("flow.shear_rate = {rate}: must be a finite number"));
            }
            if !(periodic[0] && periodic[1]) {
                return err(
                    "flow.shear_rate needs periodic boundaries along x and y (Lees–Edwards: flow along x, \
                     gradient along y); system.boundary makes one of them open",
                );
            }
            flow.shear_rate = rate;
        }
        if let Some(g) = f.poiseuille_force {
            if !g.is_finite() {
                return err(format!("flow.poiseuille_force = {g}: must be a finite number"));
            }
            if !periodic[1] {
                return err("flow.poiseuille_force needs a periodic y axis (the two halves of the box along y)");
            }
            if g != 0.0 && flow.shear_rate != 0.0 {
                return err("flow.shear_rate and flow.poiseuille_force are both set: give one of them");
            }
            flow.poiseuille_force = g;
        }
        let ntypes = self.types.len();
        for (k, b) in f.body_force.iter().enumerate() {
            if b.force.len() != d {
                return err(format!(
                    "flow.body_force[{k}].force has {} components: give one per dimension ({d})",
                    b.force.len()
                ));
            }
            if let Some(x) = b.force.iter().find(|x| !x.is_finite()) {
                return err(format!("flow.body_force[{k}].force has {x}: components must be finite"));
            }
            let targets: Vec<usize> = match &b.types {
                None => (0..ntypes).collect(),
                Some(names) => names
                    .iter()
                    .map(|name| {
                        self.types.iter().position(|t| &t.name == name).ok_or_else(|| {
                            let all: Vec<&str> = self.types.iter().map(|t| t.name.as_str()).collect();
                            ConfigError(format!(
                                "flow.body_force[{k}].types names \"{name}\", which is not a type; the types are {all:?}"
                            ))
                        })
                    })
                    .collect::<Result<_, _>>()?,
            };
            if flow.body_force.is_empty() {
                flow.body_force = vec![vec![0.0; d]; ntypes];
            }
            for t in targets {
                for c in 0..d {
                    flow.body_force[t][c] += b.force[c];
                }
            }
        }
        let _ = max_cutoff;
        Ok(flow)
    }
}

fn axis(k: usize) -> &'static str {
    ["x", "y", "z"][k]
}

/// A vector of one finite component per dimension, `key` naming it in the messages.
pub(crate) fn vector(key: &str, v: &[f64], d: usize) -> Result<[f64; 3], ConfigError> {
    if v.len() != d {
        return err(format!(
            "{key} has {} components: give one per dimension ({d})",
            v.len()
        ));
    }
    let mut out = [0.0; 3];
    for (i, &x) in v.iter().enumerate() {
        if !x.is_finite() {
            return err(format!("{key}[{i}] = {x}: must be finite"));
        }
        out[i] = x;
    }
    Ok(out)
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
    let word = |w: &str, key: &str| match w {
        "periodic" => Ok(true),
        "open" => Ok(false),
        other => err(format!(
            "{key} = \"{other}\": not a boundary; allowed are \"periodic\" and \"open\""
        )),
    };
    let mut out = [true; 3];
    match b {
        None => {}
        Some(toml::Value::String(w)) => {
            let p = word(w, "system.boundary")?;
            out = [p; 3];
        }
        Some(toml::Value::Array(v)) if v.len() == d => {
            for (k, w) in v.iter().enumerate() {
                match w {
                    toml::Value::String(w) => out[k] = word(w, &format!("system.boundary[{k}]"))?,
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
    let mut counts = vec![None; types.len()];
    let mut assigned = 0u64;
    let mut fractions = 0.0;
    for (k, t) in types.iter().enumerate() {
        match (t.count, t.fraction) {
            (Some(_), Some(_)) => return err(format!("types[{k}]: give count or fraction, not both")),
            (Some(c), None) => counts[k] = Some(c),
            (None, Some(f)) => {
                if !(0.0..=1.0).contains(&f) {
                    return err(format!("types[{k}].fraction = {f}: must be between 0 and 1"));
                }
                fractions += f;
                counts[k] = Some((f * n as f64).round() as u64)
            }
            (None, None) => {}
        }
        assigned = assigned.saturating_add(counts[k].unwrap_or(0));
    }
    if types.len() == 1 {
        return match (types[0].count, counts[0]) {
            (Some(c), _) if c != n => err(format!(
                "types[0].count = {c} differs from the {n} particles of [system]"
            )),
            (None, Some(c)) if c != n => err(format!(
                "types[0].fraction = {}: the only type takes all {n} particles of [system]; remove fraction",
                types[0].fraction.unwrap_or_default()
            )),
            _ => Ok(vec![n as usize]),
        };
    }
    if fractions > 1.0 + 1e-9 {
        return err(format!(
            "[[types]] fractions add up to {}: more than 1 (the whole of [system])",
            (fractions * 1e9).round() / 1e9
        ));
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

/// A weight given in `table` as the exponent `s_key` of `(1 - r/rc)^s` or by the name
/// `name_key`.
fn weight(
    table: &str,
    (s_key, s): (&str, Option<f64>),
    (name_key, name): (&str, &Option<String>),
    default_s: f64,
) -> Result<Weight, ConfigError> {
    match (s, name) {
        (Some(s), Some(n)) => err(format!(
            "{table}.{s_key} = {s} and {table}.{name_key} = \"{n}\" are both given: give an exponent \
             ({s_key}) or a named weight ({name_key}), not both"
        )),
        (None, Some(n)) => match n.as_str() {
            "lucy" => Ok(Weight::Lucy),
            other => err(format!(
                "{table}.{name_key} = \"{other}\": not a known weight; allowed is \"lucy\" (or instead an \
                 exponent {s_key} ≥ 0 for (1 - r/rc)^{s_key})"
            )),
        },
        (s, None) => {
            let s = s.unwrap_or(default_s);
            non_negative(&format!("{table}.{s_key}"), s)?;
            Ok(Weight::Power { s })
        }
    }
}

fn named_kernel(n: &str, key: &str) -> Result<Weight, ConfigError> {
    match n {
        "lucy" => Ok(Weight::Lucy),
        other => err(format!("{key} = \"{other}\": not a known kernel; allowed is \"lucy\"")),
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
                kernel: named_kernel(kernel, &format!("{key}.conservative.kernel"))?,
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
            let table = format!("{key}.dissipation");
            non_negative(&format!("{table}.gamma_par"), *gamma_par)?;
            non_negative(&format!("{table}.gamma_perp"), *gamma_perp)?;
            Dissipation::Friction {
                gamma_par: *gamma_par,
                gamma_perp: *gamma_perp,
                weight_par: weight(&table, ("s_par", *s_par), ("weight_par", weight_par), 2.0)?,
                weight_perp: weight(&table, ("s_perp", *s_perp), ("weight_perp", weight_perp), 2.0)?,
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
                    weight: weight(&k, ("s", a.s), ("weight", &a.weight), 1.0)?,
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
                kernel: named_kernel(kernel, &format!("{key}.dissipation.kernel"))?,
                number_density: *number_density,
            }
        }
    })
}

/// Bytes the state of `n` particles in `d` dimensions needs at its peak, a little more
/// than measured: positions, velocities and forces (d numbers each), spins and torques
/// (1 in 2D, 3 in 3D), type, tag and image counters (20 bytes), and the cell list,
/// sort order and sort buffers (28 bytes), with 15 % to spare. The test
/// `the_memory_estimate_tracks_the_measured_peak` compares it with the measured peak.
pub fn memory_need(n: u64, d: usize) -> u64 {
    let spin = if d == 2 { 1 } else { 3 };
    let per_particle = (8 * (3 * d + 2 * spin) + 48) as f64 * 1.15;
    n.saturating_mul(per_particle.ceil() as u64)
}

fn gib(bytes: u64) -> String {
    let g = bytes as f64 / (1u64 << 30) as f64;
    if g < 0.1 {
        format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64)
    } else {
        format!("{g:.1} GiB")
    }
}

/// Refuse systems whose state would not fit in the memory available now (`fewer`: how
/// to ask for fewer particles).
fn check_memory(n: u64, d: usize, fewer: &str) -> Result<(), ConfigError> {
    check_memory_with(n, d, fewer, &[])
}

/// [`check_memory`] with the measurements' memory (by configuration key) added.
fn check_memory_with(n: u64, d: usize, fewer: &str, measurements: &[(&str, u64)]) -> Result<(), ConfigError> {
    let particles = memory_need(n, d);
    let need = measurements.iter().fold(particles, |a, (_, b)| a.saturating_add(*b));
    let Some(avail) = available_memory() else { return Ok(()) };
    if need <= avail {
        return Ok(());
    }
    match measurements.iter().max_by_key(|(_, b)| *b) {
        Some((key, bytes)) if *bytes > particles => err(format!(
            "{key} needs about {} (its bins or lags), which with the particles' {} is more than the {} of \
             memory available; ask for fewer bins or a shorter max_lag",
            gib(*bytes),
            gib(particles),
            gib(avail)
        )),
        _ => err(format!(
            "system: {n} particles need about {}{}, more than the {} of memory available; use {fewer}",
            gib(particles),
            if measurements.is_empty() {
                String::new()
            } else {
                format!(" ({} with the measurements)", gib(need))
            },
            gib(avail)
        )),
    }
}

fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A TOML error as one line: where it is (line, column and key), and what is wrong.
fn format_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else {
        return msg;
    };
    let key = located_key(text, &span);
    if key.is_none() && span.start == 0 && msg.starts_with("missing field") {
        // toml points at the start of the file, whatever is there.
        return format!("{msg} at the top level of the file");
    }
    let before = text.get(..span.start).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before[before.rfind('\n').map_or(0, |k| k + 1)..].chars().count() + 1;
    let snippet = text.lines().nth(line - 1).unwrap_or("").trim();
    let key = key.map(|k| format!("{k}: ")).unwrap_or_default();
    format!("line {line}, column {column}: {key}{msg} (in `{snippet}`)")
}

/// The dotted key (`pairs[1].dissipation.gamma_par`) of the innermost value of `text`
/// that holds `span`, when `text` is valid TOML. toml's messages do not say where
/// in the document they are, only the span.
fn located_key(text: &str, span: &std::ops::Range<usize>) -> Option<String> {
    let root: Node = toml::from_str(text).ok()?;
    let key = root.locate(span)?;
    Some(key.trim_start_matches('.').to_string())
}

/// A TOML value with the span of every value inside it.
enum Node {
    Table(Vec<(String, toml::Spanned<Node>)>),
    Array(Vec<toml::Spanned<Node>>),
    Leaf,
}

impl Node {
    fn locate(&self, span: &std::ops::Range<usize>) -> Option<String> {
        let inside = |v: &toml::Spanned<Node>, key: String| -> Option<String> {
            if let Some(deeper) = v.get_ref().locate(span) {
                return Some(key + &deeper);
            }
            let at = v.span();
            (at.start <= span.start && span.end <= at.end).then_some(key)
        };
        match self {
            Node::Table(entries) => entries.iter().find_map(|(k, v)| inside(v, format!(".{k}"))),
            Node::Array(items) => items.iter().enumerate().find_map(|(i, v)| inside(v, format!("[{i}]"))),
            Node::Leaf => None,
        }
    }
}

impl<'de> Deserialize<'de> for Node {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Node;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a TOML value")
            }
            fn visit_bool<E>(self, _: bool) -> Result<Node, E> {
                Ok(Node::Leaf)
            }
            fn visit_i64<E>(self, _: i64) -> Result<Node, E> {
                Ok(Node::Leaf)
            }
            fn visit_u64<E>(self, _: u64) -> Result<Node, E> {
                Ok(Node::Leaf)
            }
            fn visit_f64<E>(self, _: f64) -> Result<Node, E> {
                Ok(Node::Leaf)
            }
            fn visit_str<E>(self, _: &str) -> Result<Node, E> {
                Ok(Node::Leaf)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Node, A::Error> {
                let mut items = vec![];
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Node::Array(items))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Node, A::Error> {
                let mut entries = vec![];
                while let Some(key) = map.next_key::<String>()? {
                    if key.starts_with("$__toml_private") {
                        // A date-time, given to serde as a one-key table.
                        map.next_value::<serde::de::IgnoredAny>()?;
                        return Ok(Node::Leaf);
                    }
                    entries.push((key, map.next_value()?));
                }
                Ok(Node::Table(entries))
            }
        }
        d.deserialize_any(V)
    }
}
