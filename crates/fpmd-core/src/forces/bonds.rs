//! Bonds: springs between particles named by tag, a force term
//! ([`super::term::ForceTerm`]) beside the pair interactions (docs/model.md §2).
//!
//! The pair interactions between bonded particles stay on (the DPD convention: the
//! friction and noise of every pair keep the fluctuation–dissipation balance). Bonds
//! are kept by tag, so that they survive the sort by cell and a resume unchanged. A
//! bond's force is central, `F_i = -F_j = F(r) r_ij / r`, so it conserves linear and
//! angular momentum and exerts no torque; its virial `r_ij ⊗ F_i` and energy enter the
//! pressure and the thermo.
//!
//! The bonds are evaluated one after another in the order they were given, on one
//! thread: the forces do not depend on the thread count. A run split between
//! processes has no bonds yet (a bond's partner may be on another rank).

use super::term::{ForceTerm, TermInput};
use crate::boundary::SimBox;
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::state::Particles;
use crate::virial::{outer_add, Virial};
use std::sync::Mutex;

/// The potential of one bond type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BondStyle {
    /// `V = (k/2)(r - r0)²`.
    Harmonic {
        /// The spring constant k.
        k: f64,
        /// The rest length r0 (≥ 0).
        r0: f64,
    },
    /// FENE, `V = -(k R0²/2) ln(1 - (r/R0)²)` for r < R0, with, if `wca` is given,
    /// the Weeks–Chandler–Andersen repulsion
    /// `4ε[(σ/r)¹² - (σ/r)⁶] + ε` for r < 2^(1/6) σ (Kremer & Grest, J. Chem. Phys.
    /// 92, 5057 (1990)).
    Fene {
        /// The spring constant k.
        k: f64,
        /// The largest extension R0.
        r_max: f64,
        /// The WCA part (ε, σ), if any.
        wca: Option<(f64, f64)>,
    },
}

impl BondStyle {
    /// The energy V(r) and the radial force F(r) = -V'(r) of a bond of length r; `None`
    /// past a FENE bond's largest extension (where its energy is infinite).
    pub fn energy_force(&self, r: f64) -> Option<(f64, f64)> {
        match *self {
            BondStyle::Harmonic { k, r0 } => {
                let x = r - r0;
                Some((0.5 * k * x * x, -k * x))
            }
            BondStyle::Fene { k, r_max, wca } => {
                let q = r / r_max;
                if q >= 1.0 {
                    return None;
                }
                let one_less = 1.0 - q * q;
                let mut v = -0.5 * k * r_max * r_max * one_less.ln();
                let mut f = -k * r / one_less;
                if let Some((eps, sigma)) = wca {
                    if r < 2f64.powf(1.0 / 6.0) * sigma {
                        let s6 = (sigma / r).powi(6);
                        v += 4.0 * eps * (s6 * s6 - s6) + eps;
                        f += 24.0 * eps * (2.0 * s6 * s6 - s6) / r;
                    }
                }
                Some((v, f))
            }
        }
    }

    /// Check the parameters: what is wrong, if anything.
    fn check(&self) -> Result<(), String> {
        let bad = |what: &str, x: f64| Err(format!("{what} must be finite and positive, not {x}"));
        match *self {
            BondStyle::Harmonic { k, r0 } => {
                if !(k.is_finite() && k > 0.0) {
                    return bad("a harmonic bond's k", k);
                }
                if !(r0.is_finite() && r0 >= 0.0) {
                    return Err(format!("a harmonic bond's r0 must be finite and at least 0, not {r0}"));
                }
            }
            BondStyle::Fene { k, r_max, wca } => {
                if !(k.is_finite() && k > 0.0) {
                    return bad("a FENE bond's k", k);
                }
                if !(r_max.is_finite() && r_max > 0.0) {
                    return bad("a FENE bond's R0", r_max);
                }
                if let Some((eps, sigma)) = wca {
                    if !(eps.is_finite() && eps > 0.0) {
                        return bad("a FENE bond's WCA epsilon", eps);
                    }
                    if !(sigma.is_finite() && sigma > 0.0) {
                        return bad("a FENE bond's WCA sigma", sigma);
                    }
                }
            }
        }
        Ok(())
    }

    /// The longest the bond can be: R0 for FENE, none for a harmonic spring.
    pub fn max_length(&self) -> Option<f64> {
        match *self {
            BondStyle::Harmonic { .. } => None,
            BondStyle::Fene { r_max, .. } => Some(r_max),
        }
    }
}

/// One bond: the tags of its two particles and the index of its style.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bond {
    /// The tags of the two particles.
    pub tags: (u32, u32),
    /// The bond type: an index into [`Bonds::styles`].
    pub style: usize,
}

/// A bond stretched past its largest extension during a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overstretched {
    /// The step of the evaluation that found it.
    pub step: u64,
    /// The bond.
    pub bond: Bond,
    /// Its length.
    pub length: f64,
    /// Its largest extension.
    pub limit: f64,
}

impl std::fmt::Display for Overstretched {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "at step {} the bond between particles {} and {} is {:.4} long, past its largest extension {} \
             (a FENE bond); use a smaller [integrator] timestep or start from a relaxed state",
            self.step, self.bond.tags.0, self.bond.tags.1, self.length, self.limit
        )
    }
}

/// The bonds of a system: their styles and the bonds themselves, the force term.
pub struct Bonds {
    /// The bond types.
    pub styles: Vec<BondStyle>,
    bonds: Vec<Bond>,
    /// The storage index of each tag at the last evaluation (kept to spare an
    /// allocation per step).
    index: Mutex<Vec<u32>>,
    /// The first overstretched bond met, if any.
    failure: Mutex<Option<Overstretched>>,
}

impl Bonds {
    /// Bonds of the given styles between the `n` particles tagged 0..n. Refuses a
    /// style with bad parameters, a bond to a missing tag or to itself, an unknown
    /// style, and a bond given twice (in either order).
    pub fn new(styles: Vec<BondStyle>, bonds: Vec<Bond>, n: usize) -> Result<Bonds, String> {
        for (k, s) in styles.iter().enumerate() {
            s.check().map_err(|e| format!("bond type {k}: {e}"))?;
        }
        let mut seen = std::collections::HashSet::new();
        for (k, b) in bonds.iter().enumerate() {
            let (a, c) = b.tags;
            if a as usize >= n || c as usize >= n {
                return Err(format!(
                    "bond {k} joins particles {a} and {c}, but the particles are tagged 0 to {}",
                    n.saturating_sub(1)
                ));
            }
            if a == c {
                return Err(format!("bond {k} joins particle {a} to itself"));
            }
            if b.style >= styles.len() {
                return Err(format!(
                    "bond {k} has bond type {}, but the bond types are numbered 0 to {}",
                    b.style,
                    styles.len() as i64 - 1
                ));
            }
            if !seen.insert((a.min(c), a.max(c))) {
                return Err(format!(
                    "the bond between particles {a} and {c} is given twice (bond {k})"
                ));
            }
        }
        Ok(Bonds {
            styles,
            bonds,
            index: Mutex::new(vec![]),
            failure: Mutex::new(None),
        })
    }

    /// The bonds, in the order they are evaluated.
    pub fn bonds(&self) -> &[Bond] {
        &self.bonds
    }

    /// The first bond stretched past its largest extension in an evaluation, if any
    /// (the forces of that evaluation are then not finite, which stops the run).
    pub fn overstretched(&self) -> Option<Overstretched> {
        *self.failure.lock().unwrap()
    }

    /// Check the bonds of a state before a run: the first one stretched past its
    /// largest extension, if any.
    pub fn check_lengths<D: Dim>(&self, particles: &Particles<D>, sim_box: &SimBox<D>) -> Result<(), String> {
        let index = particles.index_by_tag();
        for b in &self.bonds {
            let Some(limit) = self.styles[b.style].max_length() else {
                continue;
            };
            let (i, j) = (index[b.tags.0 as usize], index[b.tags.1 as usize]);
            let (d, _) = sim_box.minimum_image_sheared(particles.positions[i] - particles.positions[j]);
            let r = d.dot(d).sqrt();
            if r >= limit {
                return Err(format!(
                    "the bond between particles {} and {} is {r:.4} long at the start, past its largest \
                     extension {limit} (a FENE bond)",
                    b.tags.0, b.tags.1
                ));
            }
        }
        Ok(())
    }
}

impl<D: Dim> ForceTerm<D> for Bonds {
    fn add(
        &self,
        input: &TermInput<'_, D>,
        forces: &mut [D::Vector],
        _: &mut [D::Spin],
        virial: Option<&mut ExactVirial>,
    ) {
        assert!(
            input.decomposition.is_none(),
            "bonds in a run split between processes (the configuration refuses them)"
        );
        let p = input.particles;
        let mut index = self.index.lock().unwrap();
        index.resize(p.len(), 0);
        for (k, &t) in p.tags.iter().enumerate() {
            index[t as usize] = k as u32;
        }
        let mut v = Virial::default();
        for b in &self.bonds {
            let (i, j) = (index[b.tags.0 as usize] as usize, index[b.tags.1 as usize] as usize);
            let (rij, _) = input.sim_box.minimum_image_sheared(p.positions[i] - p.positions[j]);
            let r = rij.dot(rij).sqrt();
            let style = &self.styles[b.style];
            let (energy, f) = match style.energy_force(r) {
                Some(ef) => ef,
                None => {
                    let mut failure = self.failure.lock().unwrap();
                    if failure.is_none() {
                        *failure = Some(Overstretched {
                            step: input.step,
                            bond: *b,
                            length: r,
                            limit: style.max_length().unwrap_or(f64::INFINITY),
                        });
                    }
                    (f64::NAN, f64::NAN)
                }
            };
            // F(r) r_ij / r, written so that a spring of rest length 0 needs no r.
            let fi = match *style {
                BondStyle::Harmonic { k, r0: 0.0 } => rij * -k,
                _ => rij * (f / r),
            };
            forces[i] += fi;
            forces[j] -= fi;
            outer_add::<D>(&mut v.conservative, rij, fi, 1.0);
            v.potential_energy += energy;
        }
        if let Some(total) = virial {
            total.add(&v);
        }
    }

    fn failure(&self) -> Option<String> {
        self.overstretched().map(|o| o.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each style's force is minus the derivative of its energy (central differences).
    #[test]
    fn each_style_s_force_is_minus_the_derivative_of_its_energy() {
        let styles = [
            BondStyle::Harmonic { k: 4.0, r0: 0.0 },
            BondStyle::Harmonic { k: 100.0, r0: 0.86 },
            BondStyle::Fene {
                k: 30.0,
                r_max: 1.5,
                wca: None,
            },
            BondStyle::Fene {
                k: 30.0,
                r_max: 1.5,
                wca: Some((1.0, 1.0)),
            },
        ];
        for s in styles {
            for r in [0.3, 0.8, 0.97, 1.05, 1.3, 1.45] {
                let (_, f) = s.energy_force(r).unwrap();
                let h = 1e-6;
                let (vp, _) = s.energy_force(r + h).unwrap();
                let (vm, _) = s.energy_force(r - h).unwrap();
                let fd = -(vp - vm) / (2.0 * h);
                assert!(
                    (f - fd).abs() < 1e-6 * (1.0 + f.abs()),
                    "{s:?} at r = {r}: {f} against {fd}"
                );
            }
        }
        // The WCA part is continuous, with its force, at its cutoff 2^(1/6) σ.
        let s = BondStyle::Fene {
            k: 30.0,
            r_max: 1.5,
            wca: Some((1.0, 1.0)),
        };
        let plain = BondStyle::Fene {
            k: 30.0,
            r_max: 1.5,
            wca: None,
        };
        let rc = 2f64.powf(1.0 / 6.0);
        let (a, b) = (
            s.energy_force(rc - 1e-9).unwrap(),
            plain.energy_force(rc - 1e-9).unwrap(),
        );
        assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6, "{a:?} {b:?}");
        assert_eq!(plain.energy_force(1.5), None);
    }

    #[test]
    fn bad_bonds_are_refused_with_what_is_wrong() {
        let styles = vec![BondStyle::Harmonic { k: 4.0, r0: 0.0 }];
        let bond = |a, b| Bond { tags: (a, b), style: 0 };
        let err = |bonds: Vec<Bond>| Bonds::new(styles.clone(), bonds, 10).err().unwrap();
        assert_eq!(
            err(vec![bond(3, 10)]),
            "bond 0 joins particles 3 and 10, but the particles are tagged 0 to 9"
        );
        assert_eq!(err(vec![bond(4, 4)]), "bond 0 joins particle 4 to itself");
        assert_eq!(
            err(vec![bond(1, 2), bond(2, 1)]),
            "the bond between particles 2 and 1 is given twice (bond 1)"
        );
        let e = Bonds::new(styles.clone(), vec![Bond { tags: (0, 1), style: 1 }], 10)
            .err()
            .unwrap();
        assert_eq!(e, "bond 0 has bond type 1, but the bond types are numbered 0 to 0");
        let e = Bonds::new(
            vec![BondStyle::Fene {
                k: 30.0,
                r_max: -1.0,
                wca: None,
            }],
            vec![],
            10,
        )
        .err()
        .unwrap();
        assert_eq!(e, "bond type 0: a FENE bond's R0 must be finite and positive, not -1");
    }
}
