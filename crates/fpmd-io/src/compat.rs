//! Which configuration changes a resumed run may make.
//!
//! A checkpoint stores the configuration it was written under. Resuming with another
//! configuration is allowed only where the change cannot alter the trajectory:
//! `[run]` (more steps, other output intervals). Anything in `[system]`, `[[types]]`,
//! `[[pairs]]`, `[integrator]`, `[flow]`, `[[bond_types]]` or `[[chains]]` changes the
//! physics or the random numbers, and is refused with the keys that differ. `[analysis]` does not change the
//! trajectory, but the checkpoint holds the accumulators it set up: a changed
//! `[analysis]` could not continue them, so it is refused as well.

use crate::config::Config;

/// The keys (as dotted paths) whose values differ between two configurations, outside
/// `[run]` and `version`: the physics and the measurements.
pub fn physics_changes(stored: &Config, new: &Config) -> Vec<String> {
    let a = toml::Value::try_from(stored).expect("configurations serialise");
    let b = toml::Value::try_from(new).expect("configurations serialise");
    let mut out = vec![];
    if let (toml::Value::Table(a), toml::Value::Table(b)) = (a, b) {
        for key in [
            "system",
            "types",
            "pairs",
            "integrator",
            "flow",
            "analysis",
            "bond_types",
            "chains",
            "walls",
            "bodies",
            "body_contact",
        ] {
            diff(key, a.get(key), b.get(key), &mut out);
        }
    }
    out
}

fn diff(path: &str, a: Option<&toml::Value>, b: Option<&toml::Value>, out: &mut Vec<String>) {
    use toml::Value::{Array, Table};
    match (a, b) {
        // A section present on one side only: compare it key by key with an empty one.
        (Some(Table(_)), None) => diff(path, a, Some(&Table(toml::map::Map::new())), out),
        (None, Some(Table(_))) => diff(path, Some(&Table(toml::map::Map::new())), b, out),
        (Some(Table(x)), Some(Table(y))) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                diff(&format!("{path}.{k}"), x.get(k), y.get(k), out);
            }
        }
        (Some(Array(x)), Some(Array(y))) if x.len() == y.len() => {
            for (k, (u, v)) in x.iter().zip(y).enumerate() {
                diff(&format!("{path}[{k}]"), Some(u), Some(v), out);
            }
        }
        (x, y) if x == y => {}
        (x, y) => {
            let show = |v: Option<&toml::Value>| v.map_or("(absent)".to_string(), |v| v.to_string());
            out.push(format!("{path}: {} → {}", show(x), show(y)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
version = 1
[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 1
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 100
thermo_every = 10
"#;

    #[test]
    fn run_changes_are_safe_and_physics_changes_are_named() {
        let base = Config::parse(BASE).unwrap();
        let more = Config::parse(
            &BASE
                .replace("steps = 100", "steps = 500")
                .replace("thermo_every = 10", "thermo_every = 5"),
        )
        .unwrap();
        assert!(physics_changes(&base, &more).is_empty());
        let hotter = Config::parse(&BASE.replace("kT = 1.0", "kT = 1.5")).unwrap();
        assert_eq!(
            physics_changes(&base, &hotter),
            vec!["system.kT: 1.0 → 1.5".to_string()]
        );
        let g = Config::parse(&BASE.replace("gamma_par = 4.5", "gamma_par = 5.0")).unwrap();
        let d = physics_changes(&base, &g);
        assert_eq!(d.len(), 1);
        assert!(d[0].starts_with("pairs[0].dissipation.gamma_par"), "{d:?}");
        let dt = Config::parse(&BASE.replace("timestep = 0.01", "timestep = 0.02")).unwrap();
        assert!(physics_changes(&base, &dt)[0].starts_with("integrator.timestep"));
    }

    #[test]
    fn measurements_may_not_change_but_defaults_are_no_change() {
        let with = |a: &str| Config::parse(&format!("{BASE}\n[analysis]\n{a}\n")).unwrap();
        let base = with("profile = { bins = 20 }");
        // The default stated or not is the same measurement.
        assert!(physics_changes(&base, &with("profile = {}")).is_empty());
        assert_eq!(
            physics_changes(&base, &with("profile = { bins = 10 }")),
            vec!["analysis.profile.bins: 20 → 10".to_string()]
        );
        let d = physics_changes(&Config::parse(BASE).unwrap(), &base);
        // A section on one side only is compared key by key with an empty one.
        assert!(d.contains(&"analysis.profile.bins: (absent) → 20".to_string()), "{d:?}");
        assert!(d.iter().all(|c| c.starts_with("analysis.profile.")), "{d:?}");
    }
}
