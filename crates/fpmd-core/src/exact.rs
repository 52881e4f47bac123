//! Sums that do not depend on the order of their terms.
//!
//! Floating-point addition is not associative, so a sum of per-block terms taken in
//! another order (other threads, another split of the box between processes) differs
//! in the last bits. Here each term is rounded once to a fixed point of 2⁻⁶⁴ and the
//! fixed-point numbers are added as integers, which is exact, so every order gives the
//! same bits. The range is ±2⁶³ ≈ 9·10¹⁸ and the resolution 5·10⁻²⁰, far beyond the
//! sums of a simulation (the virial of 10⁷ particles is about 10⁹).

use crate::virial::{Tensor, Virial};

/// The fixed-point scale, 2⁶⁴.
const SCALE: f64 = 18_446_744_073_709_551_616.0;

/// An order-independent sum of `f64` terms.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExactSum(i128);

impl ExactSum {
    /// Add a term (rounded toward zero to a multiple of 2⁻⁶⁴).
    #[inline(always)]
    pub fn add(&mut self, x: f64) {
        self.0 = self.0.wrapping_add((x * SCALE) as i128);
    }

    /// Add another sum.
    #[inline(always)]
    pub fn merge(&mut self, o: ExactSum) {
        self.0 = self.0.wrapping_add(o.0);
    }

    /// The sum, rounded to the nearest `f64`.
    pub fn value(&self) -> f64 {
        self.0 as f64 / SCALE
    }

    /// The sum as two words, for sending between processes.
    pub fn to_words(self) -> [u64; 2] {
        [self.0 as u64, (self.0 >> 64) as u64]
    }

    /// A sum from [`ExactSum::to_words`].
    pub fn from_words(w: [u64; 2]) -> Self {
        ExactSum((w[0] as u128 | (w[1] as u128) << 64) as i128)
    }
}

/// A virial summed exactly: block by block, in any order.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExactVirial {
    conservative: [[ExactSum; 3]; 3],
    dissipative: [[ExactSum; 3]; 3],
    random: [[ExactSum; 3]; 3],
    potential_energy: ExactSum,
}

impl ExactVirial {
    /// The number of [`ExactSum`]s in a virial.
    pub const SUMS: usize = 28;

    /// Add one block's virial.
    pub fn add(&mut self, v: &Virial) {
        fn add_t(s: &mut [[ExactSum; 3]; 3], t: &Tensor) {
            for a in 0..3 {
                for b in 0..3 {
                    s[a][b].add(t[a][b]);
                }
            }
        }
        add_t(&mut self.conservative, &v.conservative);
        add_t(&mut self.dissipative, &v.dissipative);
        add_t(&mut self.random, &v.random);
        self.potential_energy.add(v.potential_energy);
    }

    /// Add another exact virial.
    pub fn merge(&mut self, o: &ExactVirial) {
        for (a, b) in self.sums_mut().into_iter().zip(o.sums()) {
            a.merge(b);
        }
    }

    /// The virial, rounded.
    pub fn value(&self) -> Virial {
        let t = |s: &[[ExactSum; 3]; 3]| {
            let mut out = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    out[a][b] = s[a][b].value();
                }
            }
            out
        };
        Virial {
            conservative: t(&self.conservative),
            dissipative: t(&self.dissipative),
            random: t(&self.random),
            potential_energy: self.potential_energy.value(),
        }
    }

    /// The sums in a fixed order.
    pub fn sums(&self) -> Vec<ExactSum> {
        let mut out = Vec::with_capacity(Self::SUMS);
        for t in [&self.conservative, &self.dissipative, &self.random] {
            out.extend(t.iter().flatten().copied());
        }
        out.push(self.potential_energy);
        out
    }

    fn sums_mut(&mut self) -> Vec<&mut ExactSum> {
        let mut out: Vec<&mut ExactSum> = Vec::with_capacity(Self::SUMS);
        let ExactVirial {
            conservative,
            dissipative,
            random,
            potential_energy,
        } = self;
        for t in [conservative, dissipative, random] {
            out.extend(t.iter_mut().flatten());
        }
        out.push(potential_energy);
        out
    }

    /// A virial from the sums of [`ExactVirial::sums`].
    pub fn from_sums(s: &[ExactSum]) -> Self {
        assert_eq!(s.len(), Self::SUMS, "a virial has {} sums", Self::SUMS);
        let mut v = ExactVirial::default();
        for (a, b) in v.sums_mut().into_iter().zip(s) {
            *a = *b;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any order of the terms gives the same bits; the value is the sum to 1e-15.
    #[test]
    fn order_does_not_matter() {
        let terms: Vec<f64> = (0..10_000)
            .map(|k| ((k as f64 * 0.7548776662).fract() - 0.5) * 10f64.powi(k % 13 - 6))
            .collect();
        let mut fwd = ExactSum::default();
        for &t in &terms {
            fwd.add(t);
        }
        let mut back = ExactSum::default();
        for &t in terms.iter().rev() {
            back.add(t);
        }
        let mut halves = ExactSum::default();
        let mut second = ExactSum::default();
        for &t in &terms[..5000] {
            halves.add(t);
        }
        for &t in &terms[5000..] {
            second.add(t);
        }
        halves.merge(second);
        assert_eq!(fwd, back);
        assert_eq!(fwd, halves);
        // Against a compensated (Neumaier) sum, good to an ulp or so: the fixed point
        // adds at most 2⁻⁶⁴ of truncation per term.
        let (mut sum, mut comp) = (0.0f64, 0.0f64);
        for &t in &terms {
            let s = sum + t;
            comp += if sum.abs() >= t.abs() {
                (sum - s) + t
            } else {
                (t - s) + sum
            };
            sum = s;
        }
        let reference = sum + comp;
        let tolerance = 4.0 * f64::EPSILON * reference.abs() + terms.len() as f64 / SCALE;
        assert!(
            (fwd.value() - reference).abs() <= tolerance,
            "{} vs {reference}",
            fwd.value()
        );
        assert_eq!(ExactSum::from_words(fwd.to_words()), fwd);
        let mut neg = ExactSum::default();
        neg.add(-3.25);
        assert_eq!(ExactSum::from_words(neg.to_words()).value(), -3.25);
    }
}
