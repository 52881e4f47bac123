//! Bonded chains in a run: their topology, from `[[chains]]` or from the `[initial]`
//! file, the random walk that lays generated chains out, and the bonds force term
//! ([`fpmd_core::forces::bonds::Bonds`]) that [`crate::setup`] adds.
//!
//! The topology is a function of the configuration and the `[initial]` file alone:
//! generated chains are numbered by tag (chain `c`'s bead `b` is tag
//! `first_tag + c·length + b`), a file's bonds name its particle ids, which become
//! tags in the file's id order. A resumed run rebuilds it the same way (reading the
//! file again, whose path the checkpoint's configuration keeps).

use crate::config::{PolymerPlan, Resolved};
use crate::files::{self, LoadedState};
use crate::initial::InitialPlan;
use fpmd_core::boundary::SimBox;
use fpmd_core::forces::bonds::{Bond, Bonds};
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::state::Particles;
use std::collections::HashMap;

/// The bonds of `plan`, by tag: the generated chains', or those of the `[initial]`
/// file of `r` (read again).
pub fn topology(plan: &PolymerPlan, r: &Resolved) -> Result<Vec<Bond>, String> {
    if !plan.from_file {
        return Ok(chain_bonds(plan));
    }
    let InitialPlan::File(spec) = &r.initial else {
        unreachable!("a plan from a file has an [initial] file (config::polymers::resolve)")
    };
    let state = files::read_state(&spec.path, spec.format, spec.frame, &spec.options).map_err(|e| {
        format!(
            "the bonds of this run are those of its [initial] file, which cannot be read: {e} (a resumed run \
             reads it again: restore it where the configuration names it)"
        )
    })?;
    file_bonds(plan, &state)
}

/// The bonds of the generated chains, chain after chain, bead after bead.
pub fn chain_bonds(plan: &PolymerPlan) -> Vec<Bond> {
    let mut out = vec![];
    for ch in &plan.chains {
        for c in 0..ch.count {
            let first = ch.first_tag as usize + c * ch.length;
            for b in 0..ch.length - 1 {
                out.push(Bond {
                    tags: ((first + b) as u32, (first + b + 1) as u32),
                    style: ch.bond_type,
                });
            }
        }
    }
    out
}

/// A file's bonds by tag, their types matched by name to `[[bond_types]]` (a LAMMPS
/// bond type left unnamed, "2", is the configuration's second bond type).
pub fn file_bonds(plan: &PolymerPlan, state: &LoadedState) -> Result<Vec<Bond>, String> {
    let src = &state.source;
    if state.bonds.is_empty() {
        return Err(format!(
            "{src} holds no bonds (no Bonds section, or bonds/N = 0), but the configuration gives \
             [[bond_types]]: give [[chains]] instead, or a file with bonds"
        ));
    }
    let tag_of: HashMap<u64, u32> = state
        .particles
        .iter()
        .enumerate()
        .map(|(k, p)| (p.id, k as u32))
        .collect();
    let mut style_of: HashMap<&str, usize> = HashMap::new();
    let mut out = Vec::with_capacity(state.bonds.len());
    for (k, b) in state.bonds.iter().enumerate() {
        let style = match style_of.get(b.kind.as_str()) {
            Some(&s) => s,
            None => {
                let s = match plan.names.iter().position(|n| *n == b.kind) {
                    Some(s) => s,
                    None => match b.kind.parse::<usize>() {
                        Ok(n) if (1..=plan.names.len()).contains(&n) => n - 1,
                        _ => {
                            return Err(format!(
                                "{src}: bond {} has bond type \"{}\", which is not one of [[bond_types]] {:?} \
                                 (by name; LAMMPS bond type n is the n-th bond type)",
                                k + 1,
                                b.kind,
                                plan.names
                            ))
                        }
                    },
                };
                style_of.insert(&b.kind, s);
                s
            }
        };
        let tag = |id: u64| {
            tag_of.get(&id).copied().ok_or_else(|| {
                format!(
                    "{src}: bond {} names particle {id}, which the file does not hold",
                    k + 1
                )
            })
        };
        out.push(Bond {
            tags: (tag(b.ids[0])?, tag(b.ids[1])?),
            style,
        });
    }
    Ok(out)
}

/// Lay the generated chains out by random walk: each chain starts where its first bead
/// was placed at random, and each next bead is one step of the plan's length away in a
/// random direction (a Philox stream keyed by the seed and the bead's tag). Along a
/// periodic axis the beads are wrapped into the box, their image counts keeping the
/// chain whole; along an open axis a step that would leave the box is reflected back.
pub fn lay_out_chains<D: Dim>(plan: &PolymerPlan, particles: &mut Particles<D>, sim_box: &SimBox<D>, seed: u64) {
    let rng = Rng::new(seed, Stream::InitialPositions);
    let index = particles.index_by_tag();
    for ch in &plan.chains {
        for c in 0..ch.count {
            let first = ch.first_tag as usize + c * ch.length;
            let mut at = particles.positions[index[first]];
            for b in 1..ch.length {
                let tag = (first + b) as u32;
                // Stage 1: the random placement of the beads used stage 0.
                let g = rng.particle_normals(0, 1, 0, tag);
                let mut dir = D::Vector::zero();
                for k in 0..D::D {
                    dir[k] = g[k];
                }
                let norm = dir.dot(dir).sqrt();
                at += dir * (ch.step / norm.max(1e-300));
                for k in 0..D::D {
                    let l = sim_box.lengths[k];
                    if !sim_box.periodic[k] {
                        if at[k] < 0.0 {
                            at[k] = -at[k];
                        }
                        if at[k] > l {
                            at[k] = 2.0 * l - at[k];
                        }
                        at[k] = at[k].clamp(0.0, l);
                    }
                }
                let i = index[tag as usize];
                let mut x = at;
                let mut image = [0; 3];
                sim_box.wrap(&mut x, &mut image);
                particles.positions[i] = x;
                particles.images[i] = image;
            }
        }
    }
}

/// The bonds force term of `r` for the state `particles`, checked: every bond's tags
/// exist, no bond is given twice, no FENE bond is stretched past its largest
/// extension. `None` when the configuration has no bonds.
pub fn bonds_term<D: Dim>(
    r: &Resolved,
    particles: &Particles<D>,
    sim_box: &SimBox<D>,
) -> Result<Option<Bonds>, String> {
    let Some(plan) = &r.polymers else { return Ok(None) };
    let bonds = topology(plan, r)?;
    let n = particles.len();
    let named = |e: String| format!("{}: {e}", bonds_origin(plan));
    let term = Bonds::new(plan.styles.clone(), bonds, n).map_err(named)?;
    term.check_lengths(particles, sim_box).map_err(named)?;
    Ok(Some(term))
}

fn bonds_origin(plan: &PolymerPlan) -> &'static str {
    if plan.from_file {
        "the bonds of the [initial] file"
    } else {
        "the bonds of [[chains]]"
    }
}

/// The refusal of bonds in a run split between processes.
pub const NOT_SPLIT: &str = "bonds ([[bond_types]]) are not supported yet in a run split between MPI processes \
                             (a bond's two beads may sit on different ranks): run on one process, with threads \
                             (--threads)";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::{Bond as FileBond, LoadedParticle, Place};
    use fpmd_core::forces::bonds::BondStyle;

    fn state(ids: &[u64], bonds: &[(&str, [u64; 2])]) -> LoadedState {
        LoadedState {
            source: "chains.gsd, frame 0".into(),
            dimension: 3,
            lower: [0.0; 3],
            lengths: [4.0; 3],
            type_names: vec!["bead".into()],
            type_masses: vec![None],
            single_precision: true,
            momenta_unscaled: false,
            particles: ids
                .iter()
                .enumerate()
                .map(|(k, &id)| LoadedParticle {
                    place: Place::Index(k),
                    id,
                    type_index: 0,
                    position: [0.5 * k as f64, 0.0, 0.0],
                    velocity: None,
                    spin: None,
                    mass: None,
                    image: [0; 3],
                })
                .collect(),
            bonds: bonds
                .iter()
                .map(|&(kind, ids)| FileBond { kind: kind.into(), ids })
                .collect(),
        }
    }

    fn plan() -> PolymerPlan {
        let spring = BondStyle::Harmonic { k: 4.0, r0: 0.0 };
        PolymerPlan {
            names: vec!["soft".into(), "stiff".into()],
            styles: vec![spring, spring],
            chains: vec![],
            from_file: true,
        }
    }

    #[test]
    fn a_files_bonds_become_tags_and_bond_types_by_name_or_number() {
        // Ids 10, 20, 30 are tags 0, 1, 2; "stiff" by name, "1" (a LAMMPS number) is "soft".
        let s = state(&[10, 20, 30], &[("stiff", [10, 20]), ("1", [30, 20])]);
        let bonds = file_bonds(&plan(), &s).unwrap();
        assert_eq!(
            bonds,
            vec![Bond { tags: (0, 1), style: 1 }, Bond { tags: (2, 1), style: 0 }]
        );
        let e = file_bonds(&plan(), &state(&[10, 20], &[("rope", [10, 20])])).unwrap_err();
        assert_eq!(
            e,
            "chains.gsd, frame 0: bond 1 has bond type \"rope\", which is not one of [[bond_types]] [\"soft\", \
             \"stiff\"] (by name; LAMMPS bond type n is the n-th bond type)"
        );
        let e = file_bonds(&plan(), &state(&[10, 20], &[("soft", [10, 40])])).unwrap_err();
        assert_eq!(
            e,
            "chains.gsd, frame 0: bond 1 names particle 40, which the file does not hold"
        );
        let e = file_bonds(&plan(), &state(&[10, 20], &[])).unwrap_err();
        assert!(e.starts_with("chains.gsd, frame 0 holds no bonds"), "{e}");
    }
}
