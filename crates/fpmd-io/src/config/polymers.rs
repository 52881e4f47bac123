//! `[[bond_types]]`, `[[angle_types]]` and `[[chains]]`: bonded chains
//! (docs/configuration.md, "Polymers"), and their validation.
//!
//! A bond type names a potential ([`BondStyle`]: harmonic, FENE with or without the
//! WCA repulsion). The bonds come either from `[[chains]]`, linear chains laid out by
//! random walk at the start of a new run ([`crate::polymers`]), or from the `Bonds`
//! (LAMMPS) or `bonds/*` (GSD) of the `[initial]` file. An angle type
//! ([`AngleStyle`]: harmonic in θ or in cos θ) names the potential of the angle at a
//! bead between two bonds; the angles come from the `angle_type` of `[[chains]]` (one
//! at every inner bead) or from the file's `Angles` (LAMMPS) or `angles/*` (GSD). The
//! checkpoint keeps the topology, so a resumed run does not read the file again.

use super::{ConfigError, InitialPlan};
use fpmd_core::forces::bonds::{AngleStyle, BondStyle};
use serde::{Deserialize, Serialize};

fn err<T>(msg: impl Into<String>) -> Result<T, ConfigError> {
    Err(ConfigError(msg.into()))
}

/// `[[bond_types]]`: one bond potential.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BondTypeConfig {
    /// The name, which `[[chains]]` and the file's bond types refer to.
    pub name: String,
    /// "harmonic" or "fene".
    pub style: String,
    /// The spring constant k.
    pub k: f64,
    /// harmonic: the rest length (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r0: Option<f64>,
    /// fene: the largest extension R0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_max: Option<f64>,
    /// fene: the WCA repulsion, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wca: Option<WcaConfig>,
}

/// `bond_types.wca`: `4ε[(σ/r)¹² - (σ/r)⁶] + ε` below `2^(1/6) σ`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WcaConfig {
    /// ε.
    pub epsilon: f64,
    /// σ.
    pub sigma: f64,
}

/// `[[angle_types]]`: one angle potential.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AngleTypeConfig {
    /// The name, which `[[chains]]` and the file's angle types refer to.
    pub name: String,
    /// "harmonic" ((k/2)(θ - θ0)²) or "cosine" ((k/2)(cos θ - cos θ0)²).
    pub style: String,
    /// The stiffness k (≥ 0).
    pub k: f64,
    /// The rest angle θ0 in degrees, 0 to 180.
    pub theta0: f64,
}

/// `[[chains]]`: linear chains generated at the start of a new run.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChainConfig {
    /// How many chains.
    pub count: u64,
    /// Beads per chain (at least 2).
    pub length: u64,
    /// The type of the beads.
    #[serde(rename = "type")]
    pub bead_type: String,
    /// The bond type (default: the only one of `[[bond_types]]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bond_type: Option<String>,
    /// The angle type of the angle at every inner bead (default: no angles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angle_type: Option<String>,
    /// The step of the random walk (default: the root-mean-square length of a free
    /// bond at kT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bond_length: Option<f64>,
}

/// Chains of one `[[chains]]` entry, resolved: chain `c`'s bead `b` is the particle of
/// tag `first_tag + c·length + b`.
#[derive(Clone, Debug, PartialEq)]
pub struct ChainSpec {
    /// How many chains.
    pub count: usize,
    /// Beads per chain.
    pub length: usize,
    /// The bead type.
    pub bead_type: usize,
    /// The bond type.
    pub bond_type: usize,
    /// The angle type of the inner beads' angles, if any.
    pub angle_type: Option<usize>,
    /// The step of the random walk that lays them out.
    pub step: f64,
    /// The tag of the first bead of the first chain.
    pub first_tag: u32,
}

/// The bonds of a run, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct PolymerPlan {
    /// The bond types' names.
    pub names: Vec<String>,
    /// Their potentials.
    pub styles: Vec<BondStyle>,
    /// The angle types' names.
    pub angle_names: Vec<String>,
    /// Their potentials.
    pub angle_styles: Vec<AngleStyle>,
    /// Generated chains (empty when the bonds come from the file).
    pub chains: Vec<ChainSpec>,
    /// Whether the bonds are those of the `[initial]` file.
    pub from_file: bool,
}

impl PolymerPlan {
    /// The longest bond a histogram of bond lengths needs: the largest FENE extension,
    /// or for a harmonic spring r0 + 6 √(kT/k) (six standard deviations of one
    /// component).
    pub fn histogram_reach(&self, kt: f64) -> f64 {
        self.styles
            .iter()
            .map(|s| match *s {
                BondStyle::Harmonic { k, r0 } => r0 + 6.0 * (kt / k).sqrt(),
                BondStyle::Fene { r_max, .. } => r_max,
            })
            .fold(0.0, f64::max)
            .max(1e-3)
    }
}

/// What the validation of the bonds needs of the rest of the configuration.
pub struct Context<'a> {
    /// The dimension.
    pub dimension: usize,
    /// kT.
    pub kt: f64,
    /// The type names.
    pub types: &'a [String],
    /// The particles of each type.
    pub counts: &'a [usize],
    /// The box.
    pub box_lengths: &'a [f64],
    /// Periodic along each axis.
    pub periodic: &'a [bool; 3],
    /// Where the particles come from.
    pub initial: &'a InitialPlan,
}

fn positive(key: &str, x: f64) -> Result<(), ConfigError> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        err(format!("{key} = {x}: must be a finite number > 0"))
    }
}

impl BondTypeConfig {
    fn resolve(&self, key: &str) -> Result<BondStyle, ConfigError> {
        positive(&format!("{key}.k"), self.k)?;
        let only = |style: &str, keys: &[(&str, bool)]| -> Result<(), ConfigError> {
            match keys.iter().find(|(_, given)| *given) {
                Some((k, _)) => err(format!("{key}.{k} does not apply to style = \"{style}\"")),
                None => Ok(()),
            }
        };
        match self.style.as_str() {
            "harmonic" => {
                only(
                    "harmonic",
                    &[("r_max", self.r_max.is_some()), ("wca", self.wca.is_some())],
                )?;
                let r0 = self.r0.unwrap_or(0.0);
                if !(r0.is_finite() && r0 >= 0.0) {
                    return err(format!("{key}.r0 = {r0}: must be a finite number ≥ 0"));
                }
                Ok(BondStyle::Harmonic { k: self.k, r0 })
            }
            "fene" => {
                only("fene", &[("r0", self.r0.is_some())])?;
                let Some(r_max) = self.r_max else {
                    return err(format!("{key}: a FENE bond needs r_max, its largest extension R0"));
                };
                positive(&format!("{key}.r_max"), r_max)?;
                let wca = match &self.wca {
                    None => None,
                    Some(w) => {
                        positive(&format!("{key}.wca.epsilon"), w.epsilon)?;
                        positive(&format!("{key}.wca.sigma"), w.sigma)?;
                        Some((w.epsilon, w.sigma))
                    }
                };
                Ok(BondStyle::Fene { k: self.k, r_max, wca })
            }
            other => err(format!(
                "{key}.style = \"{other}\": allowed are \"harmonic\" ((k/2)(r - r0)²) and \"fene\" \
                 (-(k R0²/2) ln(1 - (r/R0)²), with the WCA repulsion if wca is given)"
            )),
        }
    }
}

impl AngleTypeConfig {
    fn resolve(&self, key: &str) -> Result<AngleStyle, ConfigError> {
        if !(self.k.is_finite() && self.k >= 0.0) {
            return err(format!("{key}.k = {}: must be a finite number ≥ 0", self.k));
        }
        if !(self.theta0.is_finite() && (0.0..=180.0).contains(&self.theta0)) {
            return err(format!(
                "{key}.theta0 = {}: must be an angle in degrees from 0 to 180",
                self.theta0
            ));
        }
        let (k, theta0) = (self.k, self.theta0.to_radians());
        match self.style.as_str() {
            "harmonic" => Ok(AngleStyle::Harmonic { k, theta0 }),
            "cosine" => Ok(AngleStyle::Cosine { k, theta0 }),
            other => err(format!(
                "{key}.style = \"{other}\": allowed are \"harmonic\" ((k/2)(θ - θ0)², LAMMPS angle_style \
                 harmonic) and \"cosine\" ((k/2)(cos θ - cos θ0)², LAMMPS cosine/squared)"
            )),
        }
    }
}

/// A type name: non-empty, without spaces, not used before.
fn check_name(key: &str, name: &str, names: &[String]) -> Result<(), ConfigError> {
    if name.is_empty() || name.contains(char::is_whitespace) {
        return err(format!("{key}.name = \"{name}\": must be non-empty, without spaces"));
    }
    if names.iter().any(|n| n == name) {
        return err(format!("{key}.name = \"{name}\": the name is used twice"));
    }
    Ok(())
}

/// The bonds and angles of a configuration: `None` without `[[bond_types]]`.
pub fn resolve(
    bond_types: &[BondTypeConfig],
    angle_types: &[AngleTypeConfig],
    chains: &[ChainConfig],
    c: &Context,
) -> Result<Option<PolymerPlan>, ConfigError> {
    if bond_types.is_empty() {
        if !chains.is_empty() {
            return err("[[chains]] are given without [[bond_types]]: give the bond type of their bonds");
        }
        if !angle_types.is_empty() {
            return err(
                "[[angle_types]] are given without [[bond_types]]: angles are between bonds; give the bond types \
                 too",
            );
        }
        return Ok(None);
    }
    let mut angle_names = vec![];
    let mut angle_styles = vec![];
    for (k, a) in angle_types.iter().enumerate() {
        let key = format!("angle_types[{k}]");
        check_name(&key, &a.name, &angle_names)?;
        angle_styles.push(a.resolve(&format!("{key} (\"{}\")", a.name))?);
        angle_names.push(a.name.clone());
    }
    let mut names = vec![];
    let mut styles = vec![];
    for (k, b) in bond_types.iter().enumerate() {
        let key = format!("bond_types[{k}]");
        check_name(&key, &b.name, &names)?;
        let style = b.resolve(&format!("{key} (\"{}\")", b.name))?;
        // Along a periodic axis a bond is measured by the minimum image: it must stay
        // shorter than half the box.
        let reach = match style {
            BondStyle::Harmonic { r0, .. } => r0,
            BondStyle::Fene { r_max, .. } => r_max,
        };
        for a in 0..c.dimension {
            let half = 0.5 * c.box_lengths[a];
            if c.periodic[a] && reach >= half {
                return err(format!(
                    "{key} (\"{}\"): its length {reach} ({}) is not shorter than half the periodic box along \
                     {} ({half}); bonds are measured by the minimum image, so make the box longer than {}",
                    b.name,
                    if matches!(style, BondStyle::Harmonic { .. }) {
                        "r0"
                    } else {
                        "r_max"
                    },
                    ["x", "y", "z"][a],
                    2.0 * reach
                ));
            }
        }
        names.push(b.name.clone());
        styles.push(style);
    }
    let from_file = matches!(c.initial, InitialPlan::File(_));
    if chains.is_empty() && !from_file {
        return err(
            "[[bond_types]] are given but no bonds: add [[chains]] (generated chains) or read a state with its \
             bonds from a file ([initial] file = ..., with a Bonds section or bonds/*)",
        );
    }
    if !chains.is_empty() {
        match c.initial {
            InitialPlan::Random => {}
            InitialPlan::File(_) => {
                return err(
                    "[[chains]] generate chains at random, and an [initial] file brings its own state and bonds: \
                     give one or the other",
                )
            }
            InitialPlan::Generated(_) => {
                return err(
                    "[[chains]] are laid out by random walk, which needs [initial] kind = \"random\" (the \
                     default) without regions",
                )
            }
        }
    }
    // The tags of each type's particles in a random start: type 0 first, then 1, ...
    let mut next_tag: Vec<usize> = c
        .counts
        .iter()
        .scan(0, |start, &n| {
            let s = *start;
            *start += n;
            Some(s)
        })
        .collect();
    let ends: Vec<usize> = next_tag.iter().zip(c.counts).map(|(s, n)| s + n).collect();
    let mut out = vec![];
    for (k, ch) in chains.iter().enumerate() {
        let key = format!("chains[{k}]");
        if ch.count == 0 {
            return err(format!("{key}.count = 0: must be at least 1"));
        }
        if ch.length < 2 {
            return err(format!("{key}.length = {}: a chain has at least 2 beads", ch.length));
        }
        let Some(t) = c.types.iter().position(|n| *n == ch.bead_type) else {
            return err(format!(
                "{key}.type = \"{}\" is not a type; the types are {:?}",
                ch.bead_type, c.types
            ));
        };
        let bond_type = match &ch.bond_type {
            Some(name) => match names.iter().position(|n| n == name) {
                Some(b) => b,
                None => {
                    return err(format!(
                        "{key}.bond_type = \"{name}\" is not a bond type; the bond types are {names:?}"
                    ))
                }
            },
            None if names.len() == 1 => 0,
            None => return err(format!("{key}: give bond_type, one of the bond types {names:?}")),
        };
        let angle_type = match &ch.angle_type {
            None => None,
            Some(name) => match angle_names.iter().position(|n| n == name) {
                Some(_) if ch.length < 3 => {
                    return err(format!(
                        "{key}.angle_type = \"{name}\": a chain of {} beads has no angle (the angles are at the \
                         inner beads)",
                        ch.length
                    ))
                }
                Some(a) => Some(a),
                None => {
                    return err(format!(
                        "{key}.angle_type = \"{name}\" is not an angle type; the angle types are {angle_names:?}"
                    ))
                }
            },
        };
        let beads = ch.count.saturating_mul(ch.length);
        let left = (ends[t] - next_tag[t]) as u64;
        if beads > left {
            let used: u64 = chains[..k]
                .iter()
                .filter(|o| o.bead_type == ch.bead_type)
                .map(|o| o.count * o.length)
                .sum();
            return err(format!(
                "{key} needs {beads} beads of type \"{}\" ({} chains of {}), but the type has {} particles{}: \
                 give the type (at least) that count in [[types]]",
                ch.bead_type,
                ch.count,
                ch.length,
                c.counts[t],
                if used > 0 {
                    format!(", {used} of them in earlier [[chains]]")
                } else {
                    String::new()
                },
            ));
        }
        let step = match ch.bond_length {
            Some(l) => {
                positive(&format!("{key}.bond_length"), l)?;
                l
            }
            None => rms_length(&styles[bond_type], c.kt, c.dimension),
        };
        if !(step.is_finite() && step > 0.0) {
            return err(format!(
                "{key}: the bond type \"{}\" has no free length at kT = {} to lay the chains out with: give \
                 {key}.bond_length",
                names[bond_type], c.kt
            ));
        }
        if let Some(limit) = styles[bond_type].max_length() {
            if step >= limit {
                return err(format!(
                    "{key}.bond_length = {step} is not shorter than the largest extension {limit} of the FENE \
                     bond type \"{}\"",
                    names[bond_type]
                ));
            }
        }
        out.push(ChainSpec {
            count: ch.count as usize,
            length: ch.length as usize,
            bead_type: t,
            bond_type,
            angle_type,
            step,
            first_tag: next_tag[t] as u32,
        });
        next_tag[t] += beads as usize;
    }
    if !angle_types.is_empty() && !from_file && out.iter().all(|ch| ch.angle_type.is_none()) {
        return err(
            "[[angle_types]] are given but no angles: give angle_type in [[chains]], or read a state with its \
             angles from a file ([initial] file = ..., with an Angles section or angles/*)",
        );
    }
    Ok(Some(PolymerPlan {
        names,
        styles,
        angle_names,
        angle_styles,
        chains: out,
        from_file,
    }))
}

/// The root-mean-square length of one free bond at `kt` in `d` dimensions,
/// `⟨b²⟩ = ∫ r^(d+1) e^(-V/kT) dr / ∫ r^(d-1) e^(-V/kT) dr` (by the midpoint rule on
/// 20 000 points), or at kT = 0 the length of least energy: the step of the random walk
/// that lays chains out near equilibrium. A harmonic spring of rest length 0 gives
/// `√(d kT/k)`.
pub fn rms_length(style: &BondStyle, kt: f64, d: usize) -> f64 {
    let top = match *style {
        BondStyle::Harmonic { k, r0 } => r0 + 12.0 * (kt.max(1e-300) / k).sqrt() + 1e-12,
        BondStyle::Fene { r_max, .. } => r_max,
    };
    let n = 20_000;
    let h = top / n as f64;
    let energy = |r: f64| style.energy_force(r).map_or(f64::INFINITY, |(v, _)| v);
    if kt == 0.0 {
        return (0..n)
            .map(|i| (i as f64 + 0.5) * h)
            .min_by(|a, b| energy(*a).total_cmp(&energy(*b)))
            .unwrap_or(0.0);
    }
    let v_min = (0..n)
        .map(|i| energy((i as f64 + 0.5) * h))
        .fold(f64::INFINITY, f64::min);
    let (mut z, mut m2) = (0.0, 0.0);
    for i in 0..n {
        let r = (i as f64 + 0.5) * h;
        let w = (-(energy(r) - v_min) / kt).exp() * r.powi(d as i32 - 1);
        z += w;
        m2 += w * r * r;
    }
    (m2 / z).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    const BASE: &str = r#"
version = 1
[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 1
[[types]]
name = "solvent"
mass = 1.0
inertia = "frozen"
[[types]]
name = "bead"
mass = 1.0
inertia = "frozen"
count = 100
[[pairs]]
types = ["solvent", "solvent"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }
[[pairs]]
types = ["solvent", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }
[[pairs]]
types = ["bead", "bead"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0 }
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 10
"#;

    const SPRING: &str = "[[bond_types]]\nname = \"spring\"\nstyle = \"harmonic\"\nk = 4.0\n";
    const FENE: &str = "[[bond_types]]\nname = \"fene\"\nstyle = \"fene\"\nk = 30.0\nr_max = 1.5\n\
                        wca = { epsilon = 1.0, sigma = 1.0 }\n";

    fn chains(count: u64, length: u64, extra: &str) -> String {
        format!("[[chains]]\ncount = {count}\nlength = {length}\ntype = \"bead\"\n{extra}")
    }

    fn error(text: &str) -> String {
        Config::parse(&format!("{BASE}{text}")).expect_err("refused").0
    }

    #[test]
    fn chains_take_the_tags_of_their_type_in_order() {
        let text = format!(
            "{BASE}{SPRING}{FENE}{}{}",
            chains(4, 10, "bond_type = \"spring\"\n"),
            chains(6, 10, "bond_type = \"fene\"\n")
        );
        let r = Config::parse(&text).unwrap().resolve().unwrap();
        let plan = r.polymers.unwrap();
        // 375 particles: 275 solvent (tags 0..275), then the 100 beads.
        assert_eq!(plan.chains[0].first_tag, 275);
        assert_eq!(plan.chains[1].first_tag, 315);
        assert_eq!(plan.chains[1].bond_type, 1);
        assert!((plan.chains[0].step - (3.0f64 / 4.0).sqrt()).abs() < 1e-6);
        let bonds = crate::polymers::chain_bonds(&plan);
        assert_eq!(bonds.len(), 4 * 9 + 6 * 9);
        assert_eq!(bonds[9].tags, (285, 286));
        assert_eq!(bonds.last().unwrap().tags, (373, 374));
    }

    #[test]
    fn bad_bonds_in_the_configuration_are_refused_with_what_is_wrong() {
        assert_eq!(
            error(&chains(2, 10, "")),
            "[[chains]] are given without [[bond_types]]: give the bond type of their bonds"
        );
        assert!(error(SPRING).starts_with("[[bond_types]] are given but no bonds"));
        assert_eq!(
            error(&format!("{SPRING}{}", chains(11, 10, ""))),
            "chains[0] needs 110 beads of type \"bead\" (11 chains of 10), but the type has 100 particles: give \
             the type (at least) that count in [[types]]"
        );
        assert_eq!(
            error(&format!("{SPRING}{FENE}{}", chains(2, 10, ""))),
            "chains[0]: give bond_type, one of the bond types [\"spring\", \"fene\"]"
        );
        assert_eq!(
            error(&format!("{SPRING}{}", chains(2, 1, ""))),
            "chains[0].length = 1: a chain has at least 2 beads"
        );
        assert_eq!(
            error(&format!("{SPRING}{}", chains(2, 5, "bond_type = \"rope\"\n"))),
            "chains[0].bond_type = \"rope\" is not a bond type; the bond types are [\"spring\"]"
        );
        assert_eq!(
            error(&format!("{}{}", FENE.replace("r_max = 1.5\n", ""), chains(2, 5, ""))),
            "bond_types[0] (\"fene\"): a FENE bond needs r_max, its largest extension R0"
        );
        assert_eq!(
            error(&format!(
                "{}{}",
                FENE.replace("r_max = 1.5", "r_max = 1.5\nr0 = 1.0"),
                chains(2, 5, "")
            )),
            "bond_types[0] (\"fene\").r0 does not apply to style = \"fene\""
        );
        assert_eq!(
            error(&format!("{}{}", SPRING.replace("harmonic", "morse"), chains(2, 5, ""))),
            "bond_types[0] (\"spring\").style = \"morse\": allowed are \"harmonic\" ((k/2)(r - r0)²) and \"fene\" \
             (-(k R0²/2) ln(1 - (r/R0)²), with the WCA repulsion if wca is given)"
        );
        assert!(error(&format!(
            "{}{}",
            SPRING.replace("k = 4.0", "k = 4.0\nr0 = 3.0"),
            chains(2, 5, "")
        ))
        .contains("is not shorter than half the periodic box along x (2.5)"));
        assert_eq!(
            error(&format!("{FENE}{}", chains(2, 5, "bond_length = 1.6\n"))),
            "chains[0].bond_length = 1.6 is not shorter than the largest extension 1.5 of the FENE bond type \"fene\""
        );
        assert!(
            error(&format!("{SPRING}{}[initial]\nkind = \"lattice\"\n", chains(2, 5, "")))
                .contains("needs [initial] kind = \"random\"")
        );
        assert!(error("[analysis.polymer]\nevery = 5\n").starts_with("analysis.polymer measures chains"));
    }

    const BEND: &str = "[[angle_types]]\nname = \"bend\"\nstyle = \"harmonic\"\nk = 10.0\ntheta0 = 120.0\n";

    #[test]
    fn chains_with_an_angle_type_have_an_angle_at_every_inner_bead() {
        let text = format!(
            "{BASE}{SPRING}{BEND}{}{}",
            chains(4, 10, "angle_type = \"bend\"\n"),
            chains(6, 10, "")
        );
        let plan = Config::parse(&text).unwrap().resolve().unwrap().polymers.unwrap();
        assert_eq!(
            plan.angle_styles,
            vec![AngleStyle::Harmonic {
                k: 10.0,
                theta0: 120f64.to_radians()
            }]
        );
        let angles = crate::polymers::chain_angles(&plan);
        // Only the first entry's chains: 4 of 8 angles, from tag 275.
        assert_eq!(angles.len(), 4 * 8);
        assert_eq!(angles[0].tags, (275, 276, 277));
        assert_eq!(angles[8].tags, (285, 286, 287));
        assert_eq!(angles.last().unwrap().tags, (312, 313, 314));
    }

    #[test]
    fn bad_angles_in_the_configuration_are_refused_with_what_is_wrong() {
        let bend = |from: &str, to: &str| BEND.replace(from, to);
        let with = |extra: &str| format!("{SPRING}{}", chains(2, 5, extra));
        assert_eq!(
            error(&format!(
                "{}{}",
                with("angle_type = \"bend\"\n"),
                bend("k = 10.0", "k = -1.0")
            )),
            "angle_types[0] (\"bend\").k = -1: must be a finite number ≥ 0"
        );
        assert_eq!(
            error(&format!(
                "{}{}",
                with("angle_type = \"bend\"\n"),
                bend("120.0", "200.0")
            )),
            "angle_types[0] (\"bend\").theta0 = 200: must be an angle in degrees from 0 to 180"
        );
        assert_eq!(
            error(&format!(
                "{}{}",
                with("angle_type = \"bend\"\n"),
                bend("harmonic", "fourier")
            )),
            "angle_types[0] (\"bend\").style = \"fourier\": allowed are \"harmonic\" ((k/2)(θ - θ0)², LAMMPS \
             angle_style harmonic) and \"cosine\" ((k/2)(cos θ - cos θ0)², LAMMPS cosine/squared)"
        );
        assert_eq!(
            error(&format!("{}{BEND}", with("angle_type = \"kink\"\n"))),
            "chains[0].angle_type = \"kink\" is not an angle type; the angle types are [\"bend\"]"
        );
        assert_eq!(
            error(&format!("{SPRING}{BEND}{}", chains(2, 2, "angle_type = \"bend\"\n"))),
            "chains[0].angle_type = \"bend\": a chain of 2 beads has no angle (the angles are at the inner beads)"
        );
        assert!(error(&format!("{}{BEND}", with(""))).starts_with("[[angle_types]] are given but no angles"));
        assert!(error(BEND).starts_with("[[angle_types]] are given without [[bond_types]]"));
        assert!(error(&format!("{}{BEND}{BEND}", with("angle_type = \"bend\"\n")))
            .ends_with("name = \"bend\": the name is used twice"));
        assert!(error(&format!("{}{}", with(""), bend("k = 10.0", "k = 1.0\nr0 = 1.0"))).contains("unknown field `r0`"));
    }

    #[test]
    fn the_free_bond_length_of_a_zero_length_spring_is_exact() {
        for d in [2, 3] {
            let s = BondStyle::Harmonic { k: 4.0, r0: 0.0 };
            let b = rms_length(&s, 1.0, d);
            let exact = (d as f64 / 4.0).sqrt();
            assert!((b - exact).abs() < 1e-6 * exact, "{d}D: {b} against {exact}");
        }
        // A stiff spring sits at its rest length; FENE-WCA near 0.97 σ (Kremer–Grest).
        let stiff = rms_length(&BondStyle::Harmonic { k: 1e6, r0: 0.8 }, 1.0, 3);
        assert!((stiff - 0.8).abs() < 1e-3, "{stiff}");
        let kg = BondStyle::Fene {
            k: 30.0,
            r_max: 1.5,
            wca: Some((1.0, 1.0)),
        };
        let b = rms_length(&kg, 1.0, 3);
        assert!((0.9..1.02).contains(&b), "{b}");
        let at_zero = rms_length(&kg, 0.0, 3);
        assert!((at_zero - 0.96).abs() < 0.02, "{at_zero}");
    }
}
