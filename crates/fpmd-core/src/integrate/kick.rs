//! The kick `v += h F/m`, `ω += h N/I`, and the check that a state is finite: the
//! passes over the particles that every integrator makes.

use crate::domain::Decomposition;
use crate::math::{Dim, VectorOps};

/// A kick `v += h F/m`, `ω += h N/I` (of the non-frozen types), applied chunk by
/// chunk.
pub(crate) struct Kick<'a, D: Dim> {
    h: f64,
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    forces: &'a [D::Vector],
    torques: &'a [D::Spin],
}

impl<'a, D: Dim> Kick<'a, D> {
    pub(crate) fn new(
        h: f64,
        inv_mass: &'a [f64],
        inv_inertia: &'a [f64],
        forces: &'a [D::Vector],
        torques: &'a [D::Spin],
    ) -> Self {
        Kick {
            h,
            inv_mass,
            inv_inertia,
            forces,
            torques,
        }
    }

    /// Kick the particles `first..first + vs.len()`, whose velocities and spins are
    /// `vs` and `ws`, of the types `types[first..]`.
    #[inline(always)]
    pub(crate) fn chunk(&self, first: usize, types: &[u32], vs: &mut [D::Vector], ws: &mut [D::Spin]) {
        let n = vs.len();
        let (types, forces, torques) = (
            &types[first..first + n],
            &self.forces[first..first + n],
            &self.torques[first..first + n],
        );
        if let [inv_mass] = *self.inv_mass {
            // One type: the same product and sum for each component, over the
            // components one after another (the loops vectorise).
            let s = self.h * inv_mass;
            for (v, &f) in D::flat_mut(vs).iter_mut().zip(D::flat(forces)) {
                *v += f * s;
            }
            if self.inv_inertia[0] != 0.0 {
                let s = self.h * self.inv_inertia[0];
                for (w, &t) in D::flat_spins_mut(&mut ws[..n]).iter_mut().zip(D::flat_spins(torques)) {
                    *w += t * s;
                }
            }
            return;
        }
        for k in 0..n {
            let t = types[k] as usize;
            vs[k] += forces[k] * (self.h * self.inv_mass[t]);
            if self.inv_inertia[t] != 0.0 {
                ws[k] += torques[k] * (self.h * self.inv_inertia[t]);
            }
        }
    }
}

/// The first particle of a chunk (the positions `xs`, velocities `vs` and spins `ws`
/// of the particles from `first` on; no spins where they are still, +0 by
/// construction) that this process owns with a number that is not finite. First the
/// common case, every number finite, which a test with no branch per number shows (it
/// vectorises, where a test of each particle in turn does not); only if it fails, the
/// particles in turn.
pub(crate) fn first_not_finite<D: Dim>(
    first: usize,
    xs: &[D::Vector],
    vs: &[D::Vector],
    ws: Option<&[D::Spin]>,
    dec: Option<&Decomposition>,
) -> Option<usize> {
    if all_finite(D::flat(xs)) && all_finite(D::flat(vs)) && ws.is_none_or(|ws| all_finite(D::flat_spins(ws))) {
        return None;
    }
    (0..xs.len())
        .find(|&k| {
            !(vs[k].is_finite() && ws.is_none_or(|ws| ws[k].is_finite()) && xs[k].is_finite())
                && dec.is_none_or(|d| d.owns(first + k))
        })
        .map(|k| first + k)
}

/// Whether every number of `x` is finite: none has the exponent of an infinity or a
/// NaN (a test with no branch per number).
pub(crate) fn all_finite(x: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    x.iter()
        .fold(0, |any, v| any | u64::from(v.to_bits() & EXPONENT == EXPONENT))
        == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D3};

    #[test]
    fn all_finite_tells_infinities_and_nans_from_every_finite_number() {
        let finite = [0.0, -0.0, 1.0, -3.5, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 5e-324];
        assert!(all_finite(&finite));
        assert!(all_finite(&[]));
        for odd in [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
        ] {
            for at in 0..finite.len() {
                let mut x = finite.to_vec();
                x[at] = odd;
                assert!(!all_finite(&x), "{odd} at {at}");
            }
        }
    }

    /// A kick of a one-type system (over the components, vectorised) gives the bits
    /// of the kick particle by particle that systems of several types take: here the
    /// same type twice, so that the general form runs on the same numbers.
    #[test]
    fn a_one_type_kick_is_the_kick_particle_by_particle() {
        let n = 37;
        let rng = crate::rng::Rng::new(5, crate::rng::Stream::InitialVelocities);
        let mut k = 0;
        let mut vector = || {
            k += 1;
            let g = rng.particle_normals(0, 0, 0, k);
            Vect([g[0], 1e3 * g[1], 1e-3 * g[2]])
        };
        let forces: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let torques: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let velocities: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let spins: Vec<Vect<3>> = (0..n).map(|_| vector()).collect();
        let types = vec![0u32; n + 5];
        for inertia in [0.0, 1.0 / 0.37] {
            let (inv_mass, inv_inertia) = ([1.0 / 1.7], [inertia]);
            let one = Kick::<D3>::new(0.013, &inv_mass, &inv_inertia, &forces, &torques);
            let (mass2, inertia2) = ([inv_mass[0]; 2], [inertia; 2]);
            let general = Kick::<D3>::new(0.013, &mass2, &inertia2, &forces, &torques);
            for first in [0, 3] {
                let m = n - first;
                let (mut v1, mut w1) = (velocities[..m].to_vec(), spins[..m].to_vec());
                let (mut v2, mut w2) = (v1.clone(), w1.clone());
                one.chunk(first, &types, &mut v1, &mut w1);
                general.chunk(first, &types, &mut v2, &mut w2);
                let bits = |v: &[Vect<3>]| D3::flat(v).iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&v1), bits(&v2), "velocities, inertia {inertia}, from {first}");
                assert_eq!(bits(&w1), bits(&w2), "spins, inertia {inertia}, from {first}");
                assert_ne!(bits(&v1), bits(&velocities[..m]), "the kick changed the velocities");
                assert_eq!(
                    inertia == 0.0,
                    bits(&w1) == bits(&spins[..m]),
                    "spins kicked unless frozen"
                );
            }
        }
    }
}
