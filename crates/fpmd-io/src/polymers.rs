//! Bonded chains in a run: their topology (bonds and angles), from `[[chains]]` or
//! from the `[initial]` file, the random walk that lays generated chains out, and the
//! bonds force term ([`fpmd_core::forces::bonds::Bonds`]) that [`crate::setup`] adds.
//!
//! A new run makes the topology from the configuration and the `[initial]` file:
//! generated chains are numbered by tag (chain `c`'s bead `b` is tag
//! `first_tag + c·length + b`, with an angle at every inner bead where the chains
//! have an angle type), a file's bonds and angles name its particle ids, which become
//! tags in the file's id order. The checkpoint stores it by tag ([`Topology`]), so a
//! resumed run does not read the file again; a checkpoint written before it did is
//! resumed by making it anew.

use crate::config::{PolymerPlan, Resolved};
use crate::files::{self, LoadedState};
use crate::initial::InitialPlan;
use fpmd_core::boundary::SimBox;
use fpmd_core::forces::bonds::{Angle, Bond, Bonds};
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::rng::{Rng, Stream};
use fpmd_core::state::Particles;
use std::collections::HashMap;

/// The bonds and angles of a run, by tag.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Topology {
    /// The bonds.
    pub bonds: Vec<Bond>,
    /// The angles.
    pub angles: Vec<Angle>,
}

impl Topology {
    /// The topology of a bonds force term.
    pub fn of(bonds: &Bonds) -> Topology {
        Topology {
            bonds: bonds.bonds().to_vec(),
            angles: bonds.angles().to_vec(),
        }
    }
}

/// The bonds and angles of `plan`, by tag: the generated chains', or those of the
/// `[initial]` file of `r` (read again).
pub fn topology(plan: &PolymerPlan, r: &Resolved) -> Result<Topology, String> {
    if !plan.from_file {
        return Ok(Topology {
            bonds: chain_bonds(plan),
            angles: chain_angles(plan),
        });
    }
    let InitialPlan::File(spec) = &r.initial else {
        unreachable!("a plan from a file has an [initial] file (config::polymers::resolve)")
    };
    let state = files::read_state(&spec.path, spec.format, spec.frame, &spec.options).map_err(|e| {
        format!(
            "the bonds of this run are those of its [initial] file, which cannot be read: {e} (a resumed run \
             whose checkpoint was written by an fpmd without the topology in it reads it again: restore it \
             where the configuration names it)"
        )
    })?;
    Ok(Topology {
        bonds: file_bonds(plan, &state)?,
        angles: file_angles(plan, &state)?,
    })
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

/// The angles of the generated chains that have an angle type: one at every inner
/// bead, chain after chain.
pub fn chain_angles(plan: &PolymerPlan) -> Vec<Angle> {
    let mut out = vec![];
    for ch in &plan.chains {
        let Some(style) = ch.angle_type else { continue };
        for c in 0..ch.count {
            let first = (ch.first_tag as usize + c * ch.length) as u32;
            for b in 1..ch.length as u32 - 1 {
                out.push(Angle {
                    tags: (first + b - 1, first + b, first + b + 1),
                    style,
                });
            }
        }
    }
    out
}

/// The index of the file's type `kind` among `names`: by name, or a LAMMPS type
/// number n (1-based) for the n-th; `what` names the section for the message.
fn type_of(kind: &str, names: &[String], what: &str, at: &str) -> Result<usize, String> {
    if let Some(s) = names.iter().position(|n| n == kind) {
        return Ok(s);
    }
    match kind.parse::<usize>() {
        Ok(n) if (1..=names.len()).contains(&n) => Ok(n - 1),
        _ => Err(format!(
            "{at} has {what} type \"{kind}\", which is not one of [[{what}_types]] {names:?} (by name; LAMMPS \
             {what} type n is the n-th {what} type)"
        )),
    }
}

/// The particle ids of a file as tags (in id order).
fn tags_of(state: &LoadedState) -> HashMap<u64, u32> {
    state
        .particles
        .iter()
        .enumerate()
        .map(|(k, p)| (p.id, k as u32))
        .collect()
}

/// A file's angles by tag, their types matched by name to `[[angle_types]]` as bonds
/// are ([`file_bonds`]); none without `[[angle_types]]` (the file's are then ignored).
pub fn file_angles(plan: &PolymerPlan, state: &LoadedState) -> Result<Vec<Angle>, String> {
    let src = &state.source;
    if plan.angle_names.is_empty() {
        return Ok(vec![]);
    }
    if state.angles.is_empty() {
        return Err(format!(
            "{src} holds no angles (no Angles section, or angles/N = 0), but the configuration gives \
             [[angle_types]]: remove them, or give a file with angles"
        ));
    }
    let tag_of = tags_of(state);
    let mut out = Vec::with_capacity(state.angles.len());
    for (k, a) in state.angles.iter().enumerate() {
        let at = format!("{src}: angle {}", k + 1);
        let style = type_of(&a.kind, &plan.angle_names, "angle", &at)?;
        let tag = |id: u64| {
            tag_of
                .get(&id)
                .copied()
                .ok_or_else(|| format!("{at} names particle {id}, which the file does not hold"))
        };
        out.push(Angle {
            tags: (tag(a.ids[0])?, tag(a.ids[1])?, tag(a.ids[2])?),
            style,
        });
    }
    Ok(out)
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
    let tag_of = tags_of(state);
    let mut out = Vec::with_capacity(state.bonds.len());
    for (k, b) in state.bonds.iter().enumerate() {
        let style = type_of(&b.kind, &plan.names, "bond", &format!("{src}: bond {}", k + 1))?;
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

/// The bonds force term of `r` for the state `particles`, its topology made from the
/// configuration ([`topology`]). `None` when the configuration has no bonds.
pub fn bonds_term<D: Dim>(
    r: &Resolved,
    particles: &Particles<D>,
    sim_box: &SimBox<D>,
) -> Result<Option<Bonds>, String> {
    let Some(plan) = &r.polymers else { return Ok(None) };
    let origin = if plan.from_file {
        "the [initial] file"
    } else {
        "[[chains]]"
    };
    bonds_term_of(plan, topology(plan, r)?, origin, particles, sim_box).map(Some)
}

/// The bonds force term of `plan`'s potentials on `topology` (from `origin`, for the
/// messages), checked: every tag exists, no bond or angle is given twice, every type
/// is one of the plan's, no FENE bond is stretched past its largest extension.
pub fn bonds_term_of<D: Dim>(
    plan: &PolymerPlan,
    topology: Topology,
    origin: &str,
    particles: &Particles<D>,
    sim_box: &SimBox<D>,
) -> Result<Bonds, String> {
    let n = particles.len();
    let bonds = |e: String| format!("the bonds of {origin}: {e}");
    let angles = |e: String| format!("the angles of {origin}: {e}");
    let term = Bonds::new(plan.styles.clone(), topology.bonds, n)
        .map_err(bonds)?
        .with_angles(plan.angle_styles.clone(), topology.angles, n)
        .map_err(angles)?;
    term.check_lengths(particles, sim_box).map_err(bonds)?;
    Ok(term)
}

/// The refusal of bonds in a run split between processes.
pub const NOT_SPLIT: &str =
    "bonds and angles ([[bond_types]], [[angle_types]]) are not supported yet in a run split between MPI processes \
                             (a bond's two beads may sit on different ranks): run on one process, with threads \
                             (--threads)";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::Angle as FileAngle;
    use crate::files::{Bond as FileBond, LoadedParticle, Place};
    use fpmd_core::forces::bonds::{AngleStyle, BondStyle};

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
            angles: vec![],
        }
    }

    fn plan() -> PolymerPlan {
        let spring = BondStyle::Harmonic { k: 4.0, r0: 0.0 };
        PolymerPlan {
            names: vec!["soft".into(), "stiff".into()],
            styles: vec![spring, spring],
            angle_names: vec!["bend".into()],
            angle_styles: vec![AngleStyle::Cosine { k: 2.0, theta0: 2.0 }],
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

    #[test]
    fn a_files_angles_become_tags_and_angle_types_by_name_or_number() {
        let mut s = state(&[10, 20, 30], &[("soft", [10, 20]), ("soft", [20, 30])]);
        s.angles = vec![FileAngle {
            kind: "1".into(),
            ids: [10, 20, 30],
        }];
        assert_eq!(
            file_angles(&plan(), &s).unwrap(),
            vec![Angle {
                tags: (0, 1, 2),
                style: 0
            }]
        );
        s.angles[0].kind = "2".into();
        assert_eq!(
            file_angles(&plan(), &s).unwrap_err(),
            "chains.gsd, frame 0: angle 1 has angle type \"2\", which is not one of [[angle_types]] [\"bend\"] (by \
             name; LAMMPS angle type n is the n-th angle type)"
        );
        s.angles[0] = FileAngle {
            kind: "bend".into(),
            ids: [10, 20, 40],
        };
        assert_eq!(
            file_angles(&plan(), &s).unwrap_err(),
            "chains.gsd, frame 0: angle 1 names particle 40, which the file does not hold"
        );
        // Without [[angle_types]] the file's angles are ignored; with them, a file
        // without angles is refused.
        let mut bare = plan();
        bare.angle_names.clear();
        bare.angle_styles.clear();
        assert_eq!(file_angles(&bare, &s).unwrap(), vec![]);
        s.angles.clear();
        assert!(file_angles(&plan(), &s)
            .unwrap_err()
            .starts_with("chains.gsd, frame 0 holds no angles"));
    }
}
