//! Bonds and angles: springs between particles named by tag and potentials of the
//! angle between two bonds, one force term ([`super::term::ForceTerm`]) beside the pair
//! interactions (docs/model.md §2, "Bonded interactions").
//!
//! The pair interactions between bonded particles stay on (the DPD convention: the
//! friction and noise of every pair keep the fluctuation–dissipation balance). Bonds
//! and angles are kept by tag, so that they survive the sort by cell and a resume
//! unchanged. A bond's force is central, `F_i = -F_j = F(r) r_ij / r`, so it conserves
//! linear and angular momentum and exerts no torque; its virial `r_ij ⊗ F_i` and
//! energy enter the pressure and the thermo.
//!
//! An angle i–j–k (j the vertex) has `V(θ)` of the angle θ between `a = r_i - r_j`
//! and `b = r_k - r_j`: harmonic in θ, `(k/2)(θ - θ0)²` (LAMMPS `angle_style
//! harmonic`, whose K is k/2), or harmonic in cos θ, `(k/2)(cos θ - cos θ0)²`
//! (`cosine/squared`). With the unit vectors `â`, `b̂`, `c = cos θ = â·b̂` and
//! `s = sin θ = |b̂ - c â|`,
//!
//! ```text
//! F_i = V'(θ) (b̂ - c â) / (s |a|),   F_k = V'(θ) (â - c b̂) / (s |b|),   F_j = -F_i - F_k,
//! ```
//!
//! θ = atan2(s, c), accurate at every angle (acos of c is not, near 0 and π). At
//! θ → 0 or π the factor `1/s` meets a vector of length s: the force stays finite. At
//! exactly 0 or π the direction of the force is undefined (θ has a cone point there),
//! and the force is taken as zero, the mean over the directions; it is zero anyway
//! for the cosine style and for θ0 at that angle. Three forces that sum to zero and
//! depend only on the shape of the triangle conserve linear and angular momentum; the
//! virial is `a ⊗ F_i + b ⊗ F_k`.
//!
//! The bonds, then the angles, are evaluated one after another in the order they were
//! given, on one thread: the forces do not depend on the thread count. A run split
//! between processes has no bonds yet (a bond's partner may be on another rank).

use super::term::{ForceTerm, TermInput};
use crate::boundary::SimBox;
use crate::exact::ExactVirial;
use crate::math::{Dim, VectorOps};
use crate::state::Particles;
use crate::virial::{outer_add, Tensor, Virial};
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

/// The potential of one angle type, of the angle θ ∈ [0, π] at the vertex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AngleStyle {
    /// `V = (k/2)(θ - θ0)²`.
    Harmonic {
        /// The stiffness k (≥ 0).
        k: f64,
        /// The rest angle θ0 in radians, in [0, π].
        theta0: f64,
    },
    /// `V = (k/2)(cos θ - cos θ0)²`.
    Cosine {
        /// The stiffness k (≥ 0).
        k: f64,
        /// The rest angle θ0 in radians, in [0, π].
        theta0: f64,
    },
}

impl AngleStyle {
    /// The energy V and its derivative dV/dθ at the angle `theta`, whose cosine and
    /// sine are `cos` and `sin` (passed in, as the force needs them too).
    ///
    /// ```
    /// use fpmd_core::forces::bonds::AngleStyle;
    /// let right = std::f64::consts::FRAC_PI_2;
    /// let h = AngleStyle::Harmonic { k: 2.0, theta0: right };
    /// // At 60°: V = (2/2)(π/6)² and dV/dθ = 2 (π/3 - π/2) = -π/3.
    /// let t = std::f64::consts::FRAC_PI_3;
    /// let (v, d) = h.energy_derivative(t, t.cos(), t.sin());
    /// assert!((v - 0.27415567780803773).abs() < 1e-15 && (d + 1.0471975511965976).abs() < 1e-15);
    /// // The cosine style at 60° against 90°: V = (2/2)(1/2)², dV/dθ = -2 (1/2) sin 60°.
    /// let c = AngleStyle::Cosine { k: 2.0, theta0: right };
    /// let (v, d) = c.energy_derivative(t, t.cos(), t.sin());
    /// assert!((v - 0.25).abs() < 1e-15 && (d + 0.8660254037844386).abs() < 1e-15);
    /// ```
    pub fn energy_derivative(&self, theta: f64, cos: f64, sin: f64) -> (f64, f64) {
        match *self {
            AngleStyle::Harmonic { k, theta0 } => {
                let x = theta - theta0;
                (0.5 * k * x * x, k * x)
            }
            AngleStyle::Cosine { k, theta0 } => {
                let x = cos - theta0.cos();
                (0.5 * k * x * x, -k * x * sin)
            }
        }
    }

    /// Check the parameters: what is wrong, if anything.
    fn check(&self) -> Result<(), String> {
        let (AngleStyle::Harmonic { k, theta0 } | AngleStyle::Cosine { k, theta0 }) = *self;
        if !(k.is_finite() && k >= 0.0) {
            return Err(format!("an angle's k must be finite and at least 0, not {k}"));
        }
        if !(0.0..=std::f64::consts::PI).contains(&theta0) {
            return Err(format!(
                "an angle's theta0 must lie in [0, π] (0° to 180°), not {theta0} rad"
            ));
        }
        Ok(())
    }
}

/// One angle: the tags of its three particles, the vertex in the middle (LAMMPS's
/// order), and the index of its style.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Angle {
    /// The tags of the end, the vertex and the other end.
    pub tags: (u32, u32, u32),
    /// The angle type: an index into [`Bonds::angle_styles`].
    pub style: usize,
}

/// The angle at the vertex between `a` and `b` (the two bonds from it), its energy
/// and the forces on the two ends: `(V, F_i, F_k)`, the vertex taking `-F_i - F_k`
/// (module docs).
#[inline]
pub fn angle_forces<V: VectorOps>(style: &AngleStyle, a: V, b: V) -> (f64, V, V) {
    let (la, lb) = (a.dot(a).sqrt(), b.dot(b).sqrt());
    let (ua, ub) = (a * (1.0 / la), b * (1.0 / lb));
    let c = ua.dot(ub);
    let (wa, wb) = (ub - ua * c, ua - ub * c);
    let s = wa.dot(wa).sqrt();
    let theta = s.atan2(c);
    let (energy, dv) = style.energy_derivative(theta, c.clamp(-1.0, 1.0), s);
    // s below the smallest normal number: θ is 0 or π to the last bit (module docs).
    let scale = if s > f64::MIN_POSITIVE { dv / s } else { 0.0 };
    (energy, wa * (scale / la), wb * (scale / lb))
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

/// The bonds and angles of a system: their styles and the bonds and angles
/// themselves, the force term.
pub struct Bonds {
    /// The bond types.
    pub styles: Vec<BondStyle>,
    bonds: Vec<Bond>,
    /// The angle types.
    pub angle_styles: Vec<AngleStyle>,
    angles: Vec<Angle>,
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
            angle_styles: vec![],
            angles: vec![],
            index: Mutex::new(vec![]),
            failure: Mutex::new(None),
        })
    }

    /// These bonds with angles of the given styles between the `n` particles tagged
    /// 0..n. Refuses a style with bad parameters, an angle to a missing tag or with a
    /// particle twice, an unknown style, and an angle given twice (i–j–k and k–j–i
    /// are the same angle).
    pub fn with_angles(mut self, styles: Vec<AngleStyle>, angles: Vec<Angle>, n: usize) -> Result<Bonds, String> {
        for (k, s) in styles.iter().enumerate() {
            s.check().map_err(|e| format!("angle type {k}: {e}"))?;
        }
        let mut seen = std::collections::HashSet::new();
        for (k, an) in angles.iter().enumerate() {
            let (a, v, c) = an.tags;
            if [a, v, c].iter().any(|&t| t as usize >= n) {
                return Err(format!(
                    "angle {k} joins particles {a}, {v} and {c}, but the particles are tagged 0 to {}",
                    n.saturating_sub(1)
                ));
            }
            if a == v || v == c || a == c {
                return Err(format!(
                    "angle {k} ({a}, {v}, {c}) names a particle twice: an angle joins three particles"
                ));
            }
            if an.style >= styles.len() {
                return Err(format!(
                    "angle {k} has angle type {}, but the angle types are numbered 0 to {}",
                    an.style,
                    styles.len() as i64 - 1
                ));
            }
            if !seen.insert((a.min(c), v, a.max(c))) {
                return Err(format!("the angle {a}-{v}-{c} (vertex {v}) is given twice (angle {k})"));
            }
        }
        self.angle_styles = styles;
        self.angles = angles;
        Ok(self)
    }

    /// The bonds, in the order they are evaluated.
    pub fn bonds(&self) -> &[Bond] {
        &self.bonds
    }

    /// The angles, in the order they are evaluated.
    pub fn angles(&self) -> &[Angle] {
        &self.angles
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

impl Bonds {
    /// Visit every bond, `bond(i, j, r_ij, F_i)` (j takes −F_i), then every angle,
    /// `angle([i, j, k], a, b, F_i, F_k)` (the vertex j takes −F_i − F_k), with the
    /// storage indices of the particles and each one's energy: the forces of
    /// [`ForceTerm::add`]. A FENE bond stretched past its extension is recorded as the
    /// failure and gives NaN.
    fn visit<D: Dim>(
        &self,
        input: &TermInput<'_, D>,
        mut bond: impl FnMut(usize, usize, D::Vector, D::Vector, f64),
        mut angle: impl FnMut([usize; 3], D::Vector, D::Vector, D::Vector, D::Vector, f64),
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
            bond(i, j, rij, fi, energy);
        }
        for an in &self.angles {
            let (i, j, k) = (
                index[an.tags.0 as usize] as usize,
                index[an.tags.1 as usize] as usize,
                index[an.tags.2 as usize] as usize,
            );
            let (a, _) = input.sim_box.minimum_image_sheared(p.positions[i] - p.positions[j]);
            let (b, _) = input.sim_box.minimum_image_sheared(p.positions[k] - p.positions[j]);
            let (energy, fi, fk) = angle_forces(&self.angle_styles[an.style], a, b);
            angle([i, j, k], a, b, fi, fk, energy);
        }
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
        let v = std::cell::RefCell::new(Virial::default());
        let forces = std::cell::RefCell::new(forces);
        self.visit::<D>(
            input,
            |i, j, rij, fi, energy| {
                let mut f = forces.borrow_mut();
                f[i] += fi;
                f[j] -= fi;
                let mut v = v.borrow_mut();
                outer_add::<D>(&mut v.conservative, rij, fi, 1.0);
                v.potential_energy += energy;
            },
            |[i, j, k], a, b, fi, fk, energy| {
                let mut f = forces.borrow_mut();
                f[i] += fi;
                f[k] += fk;
                f[j] -= fi + fk;
                let mut v = v.borrow_mut();
                outer_add::<D>(&mut v.conservative, a, fi, 1.0);
                outer_add::<D>(&mut v.conservative, b, fk, 1.0);
                v.potential_energy += energy;
            },
        );
        if let Some(total) = virial {
            total.add(&v.into_inner());
        }
    }

    /// A bond's virial `r_ij ⊗ F_i` goes half to each of its particles, an angle's
    /// `a ⊗ F_i + b ⊗ F_k` a third to each of its three (LAMMPS's split, `compute
    /// stress/atom`).
    fn add_particle_stress(&self, input: &TermInput<'_, D>, stress: &mut [Tensor]) {
        let stress = std::cell::RefCell::new(stress);
        self.visit::<D>(
            input,
            |i, j, rij, fi, _| {
                let mut s = stress.borrow_mut();
                outer_add::<D>(&mut s[i], rij, fi, 0.5);
                outer_add::<D>(&mut s[j], rij, fi, 0.5);
            },
            |ijk, a, b, fi, fk, _| {
                let mut s = stress.borrow_mut();
                for p in ijk {
                    outer_add::<D>(&mut s[p], a, fi, 1.0 / 3.0);
                    outer_add::<D>(&mut s[p], b, fk, 1.0 / 3.0);
                }
            },
        );
    }

    fn failure(&self) -> Option<String> {
        self.overstretched().map(|o| o.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vect;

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

    fn rotated(v: [f64; 3]) -> Vect<3> {
        // An arbitrary rotation, so that no component is special.
        let (c1, s1, c2, s2) = (0.3f64.cos(), 0.3f64.sin(), 1.1f64.cos(), 1.1f64.sin());
        let (x, y, z) = (v[0], c1 * v[1] - s1 * v[2], s1 * v[1] + c1 * v[2]);
        Vect([c2 * x - s2 * y, s2 * x + c2 * y, z])
    }

    /// The energy of the angle of the particles at `x` (end, vertex, end).
    fn angle_energy<const N: usize>(style: &AngleStyle, x: &[Vect<N>; 3]) -> f64 {
        angle_forces(style, x[0] - x[1], x[2] - x[1]).0
    }

    /// The forces on the three particles against central differences of the energy,
    /// in 2D and 3D, from 10⁻⁴ rad to π − 10⁻⁴ rad: near 0 and π, where the harmonic
    /// style's dθ/dx holds a 1/sin θ, too. The step of the differences is 10⁻⁴ of the
    /// distance to the nearer end, so that θ(x) is smooth over it.
    #[test]
    fn each_angle_style_s_forces_are_minus_the_gradient_of_its_energy() {
        use std::f64::consts::PI;
        let deg = PI / 180.0;
        let styles = [
            AngleStyle::Harmonic {
                k: 5.0,
                theta0: 100.0 * deg,
            },
            AngleStyle::Harmonic { k: 20.0, theta0: PI },
            AngleStyle::Harmonic { k: 3.0, theta0: 0.0 },
            AngleStyle::Cosine {
                k: 5.0,
                theta0: 100.0 * deg,
            },
            AngleStyle::Cosine { k: 20.0, theta0: PI },
        ];
        let thetas = [1e-4, 1e-3, 0.3, 1.0, 100.0 * deg, 2.5, PI - 1e-3, PI - 1e-4];
        for style in styles {
            for theta in thetas {
                let h = 1e-4 * theta.min(PI - theta).min(1.0);
                let (la, lb) = (0.8, 1.3);
                let vertex = Vect([0.2, -0.4, 0.7]);
                let x3 = [
                    vertex + rotated([la, 0.0, 0.0]),
                    vertex,
                    vertex + rotated([lb * theta.cos(), lb * theta.sin(), 0.0]),
                ];
                // In the plane: the ends at 0.4 and 0.4 + θ rad around the vertex.
                let x2 = [
                    Vect([0.2 + la * 0.4f64.cos(), -0.4 + la * 0.4f64.sin()]),
                    Vect([0.2, -0.4]),
                    Vect([0.2 + lb * (theta + 0.4).cos(), -0.4 + lb * (theta + 0.4).sin()]),
                ];
                check_gradient(&style, x3, h, theta);
                check_gradient(&style, x2, h, theta);
            }
        }
    }

    fn check_gradient<const N: usize>(style: &AngleStyle, x: [Vect<N>; 3], h: f64, theta: f64) {
        let (_, fi, fk) = angle_forces(style, x[0] - x[1], x[2] - x[1]);
        let forces = [fi, -(fi + fk), fk];
        for p in 0..3 {
            for c in 0..N {
                let mut plus = x;
                let mut minus = x;
                plus[p][c] += h;
                minus[p][c] -= h;
                let fd = -(angle_energy(style, &plus) - angle_energy(style, &minus)) / (2.0 * h);
                let f = forces[p][c];
                assert!(
                    (f - fd).abs() < 1e-6 * (1.0 + f.abs()),
                    "{style:?}, {N}D, θ = {theta}, particle {p}, component {c}: {f} against {fd}"
                );
            }
        }
    }

    /// At exactly 0 and π the forces are finite: zero where the direction is undefined,
    /// and zero anyway at the rest angle.
    #[test]
    fn a_straight_or_folded_angle_has_finite_forces() {
        use std::f64::consts::PI;
        let a = Vect([1.0, 0.0, 0.0]);
        for b in [Vect([-2.0, 0.0, 0.0]), Vect([2.0, 0.0, 0.0])] {
            for style in [
                AngleStyle::Harmonic { k: 5.0, theta0: PI },
                AngleStyle::Harmonic { k: 5.0, theta0: 1.2 },
                AngleStyle::Cosine { k: 5.0, theta0: 1.2 },
            ] {
                let (v, fi, fk) = angle_forces(&style, a, b);
                assert!(
                    v.is_finite() && fi == Vect::ZERO && fk == Vect::ZERO,
                    "{style:?} {b:?}: {v} {fi:?} {fk:?}"
                );
            }
        }
        let (v, _, _) = angle_forces(&AngleStyle::Harmonic { k: 5.0, theta0: PI }, a, Vect([-2.0, 0.0, 0.0]));
        assert_eq!(v, 0.0);
    }

    #[test]
    fn bad_angles_are_refused_with_what_is_wrong() {
        let styles = vec![AngleStyle::Cosine { k: 4.0, theta0: 2.0 }];
        let angle = |a, v, c| Angle {
            tags: (a, v, c),
            style: 0,
        };
        let err = |angles: Vec<Angle>| {
            Bonds::new(vec![], vec![], 10)
                .unwrap()
                .with_angles(styles.clone(), angles, 10)
                .err()
                .unwrap()
        };
        assert_eq!(
            err(vec![angle(3, 4, 10)]),
            "angle 0 joins particles 3, 4 and 10, but the particles are tagged 0 to 9"
        );
        assert_eq!(
            err(vec![angle(3, 4, 3)]),
            "angle 0 (3, 4, 3) names a particle twice: an angle joins three particles"
        );
        assert_eq!(
            err(vec![angle(1, 2, 3), angle(3, 2, 1)]),
            "the angle 3-2-1 (vertex 2) is given twice (angle 1)"
        );
        // The same three particles around another vertex are another angle.
        assert!(Bonds::new(vec![], vec![], 10)
            .unwrap()
            .with_angles(styles.clone(), vec![angle(1, 2, 3), angle(2, 1, 3)], 10)
            .is_ok());
        let e = Bonds::new(vec![], vec![], 10)
            .unwrap()
            .with_angles(
                styles.clone(),
                vec![Angle {
                    tags: (0, 1, 2),
                    style: 1,
                }],
                10,
            )
            .err()
            .unwrap();
        assert_eq!(e, "angle 0 has angle type 1, but the angle types are numbered 0 to 0");
        let e = Bonds::new(vec![], vec![], 10)
            .unwrap()
            .with_angles(vec![AngleStyle::Harmonic { k: -1.0, theta0: 2.0 }], vec![], 10)
            .err()
            .unwrap();
        assert_eq!(e, "angle type 0: an angle's k must be finite and at least 0, not -1");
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
