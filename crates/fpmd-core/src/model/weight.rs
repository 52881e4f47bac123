//! Weight functions and smoothing kernels of the pair model.
//!
//! A weight `w(r)` gives the range of a friction or noise amplitude (docs/model.md §4,
//! friction form), or, normalised to unit integral over space, the smoothing kernel
//! `W(r)` of the smoothed-particle form. Built in: `(1 - r/r_c)^s` for any real
//! `s ≥ 0` and the Lucy kernel `(1 + 3q)(1 - q)^3`, `q = r/r_c`. More can be added in
//! Rust by implementing [`WeightFunction`] and wrapping it in [`Weight::Custom`].

use crate::math::lane::Lane;
use std::fmt::Debug;
use std::sync::Arc;

/// A user-defined weight function of `r` on `0 ≤ r ≤ cutoff` (zero beyond).
///
/// Only [`WeightFunction::value`] is required; the derivatives default to central
/// finite differences, which is accurate to about 1e-7 relative. Implement them
/// exactly where the smoothed-particle form (which needs `W'` and `W''`) is used.
pub trait WeightFunction: Send + Sync + Debug {
    /// A short name, shown by `fpmd check` and written to summaries.
    fn name(&self) -> String;
    /// `w(r)` for `0 ≤ r ≤ cutoff`.
    fn value(&self, r: f64, cutoff: f64) -> f64;
    /// `w'(r)`.
    fn derivative(&self, r: f64, cutoff: f64) -> f64 {
        let h = 1e-5 * cutoff;
        let (a, b) = ((r - h).max(0.0), (r + h).min(cutoff));
        (self.value(b, cutoff) - self.value(a, cutoff)) / (b - a)
    }
    /// `w''(r)`.
    fn second_derivative(&self, r: f64, cutoff: f64) -> f64 {
        let h = 1e-4 * cutoff;
        let (a, b) = ((r - h).max(0.0), (r + h).min(cutoff));
        (self.derivative(b, cutoff) - self.derivative(a, cutoff)) / (b - a)
    }
}

/// A weight function: `w(r)` on `[0, cutoff]`, zero beyond.
#[derive(Clone, Debug)]
pub enum Weight {
    /// `(1 - r/r_c)^s`, `s ≥ 0` (`s = 0` is a step function: 1 inside the cutoff).
    Power {
        /// The exponent s.
        s: f64,
    },
    /// The Lucy kernel shape `(1 + 3q)(1 - q)^3`, `q = r/r_c`, equal to 1 at r = 0.
    Lucy,
    /// A weight defined in Rust.
    Custom(Arc<dyn WeightFunction>),
}

impl Weight {
    /// `w(r)`; callers guarantee `r ≤ cutoff`.
    ///
    /// ```
    /// use fpmd_core::model::Weight;
    /// let w = Weight::Power { s: 2.0 };
    /// assert_eq!(w.value(0.25, 1.0), 0.5625);
    /// assert_eq!(Weight::Lucy.value(0.5, 1.0), 0.3125);
    /// ```
    #[inline(always)]
    pub fn value(&self, r: f64, cutoff: f64) -> f64 {
        match self {
            Weight::Power { s } => {
                let x = 1.0 - r / cutoff;
                power(x, *s)
            }
            Weight::Lucy => {
                let q = r / cutoff;
                let x = 1.0 - q;
                (1.0 + 3.0 * q) * x * x * x
            }
            Weight::Custom(f) => f.value(r, cutoff),
        }
    }

    /// `w'(r)`.
    pub fn derivative(&self, r: f64, cutoff: f64) -> f64 {
        match self {
            Weight::Power { s } => {
                if *s == 0.0 {
                    0.0
                } else {
                    -s / cutoff * power(1.0 - r / cutoff, s - 1.0)
                }
            }
            Weight::Lucy => {
                let q = r / cutoff;
                -12.0 * q * (1.0 - q) * (1.0 - q) / cutoff
            }
            Weight::Custom(f) => f.derivative(r, cutoff),
        }
    }

    /// `w''(r)`.
    pub fn second_derivative(&self, r: f64, cutoff: f64) -> f64 {
        match self {
            Weight::Power { s } => {
                if *s == 0.0 || *s == 1.0 {
                    0.0
                } else {
                    s * (s - 1.0) / (cutoff * cutoff) * power(1.0 - r / cutoff, s - 2.0)
                }
            }
            Weight::Lucy => {
                let q = r / cutoff;
                -12.0 * (1.0 - q) * (1.0 - 3.0 * q) / (cutoff * cutoff)
            }
            Weight::Custom(f) => f.second_derivative(r, cutoff),
        }
    }

    /// `w'(r) / r`, finite at r = 0 for the built-in kernels.
    pub fn derivative_over_r(&self, r: f64, cutoff: f64) -> f64 {
        match self {
            Weight::Lucy => {
                let q = r / cutoff;
                -12.0 * (1.0 - q) * (1.0 - q) / (cutoff * cutoff)
            }
            _ => self.derivative(r, cutoff) / r,
        }
    }

    /// The name as written in configurations.
    pub fn name(&self) -> String {
        match self {
            Weight::Power { s } => format!("(1 - r/rc)^{s}"),
            Weight::Lucy => "lucy".to_string(),
            Weight::Custom(f) => f.name(),
        }
    }

    /// `∫ w(r) dV` over the sphere (3D) or disc (2D) of radius `cutoff`, by Simpson's
    /// rule on 2000 intervals: used to normalise a weight into a smoothing kernel.
    pub fn volume_integral(&self, cutoff: f64, dimension: usize) -> f64 {
        let n = 2000;
        let h = cutoff / n as f64;
        let shell = |r: f64| match dimension {
            2 => std::f64::consts::TAU * r,
            _ => 4.0 * std::f64::consts::PI * r * r,
        };
        let mut s = 0.0;
        for k in 0..=n {
            let r = k as f64 * h;
            let c = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            s += c * shell(r) * self.value(r, cutoff);
        }
        s * h / 3.0
    }
}

/// `x^s` for `x ∈ [0, 1]`, exact and fast for the common exponents (2, 1, 0, 1/2,
/// 1/4), in one lane or several (the pair terms', [`crate::math::lane`]).
#[inline(always)]
pub(crate) fn power<L: Lane>(x: L, s: f64) -> L {
    if s == 2.0 {
        x * x
    } else if s == 1.0 {
        x
    } else if s == 0.0 {
        L::splat(1.0)
    } else if s == 0.5 {
        x.sqrt()
    } else if s == 0.25 {
        x.sqrt().sqrt()
    } else {
        x.powf(s)
    }
}

/// The exponents that [`power`] takes without `powf`.
pub(crate) const CLOSED_EXPONENTS: [f64; 5] = [2.0, 1.0, 0.0, 0.5, 0.25];

/// A smoothing kernel `W(r) = norm · w(r)` normalised to `∫ W dV = 1` in D dimensions.
#[derive(Clone, Debug)]
pub struct Kernel {
    /// The shape.
    pub weight: Weight,
    /// The support radius h (the cutoff).
    pub support: f64,
    /// The normalisation: `105/(16π h³)` for Lucy in 3D, `5/(π h²)` in 2D.
    pub norm: f64,
}

impl Kernel {
    /// The kernel of shape `weight` and support `support`, normalised in `dimension`.
    ///
    /// ```
    /// use fpmd_core::model::{Kernel, Weight};
    /// let k = Kernel::new(Weight::Lucy, 1.0, 3);
    /// assert!((k.norm - 105.0 / (16.0 * std::f64::consts::PI)).abs() < 1e-12);
    /// ```
    pub fn new(weight: Weight, support: f64, dimension: usize) -> Self {
        let norm = match (&weight, dimension) {
            (Weight::Lucy, 3) => 105.0 / (16.0 * std::f64::consts::PI * support.powi(3)),
            (Weight::Lucy, 2) => 5.0 / (std::f64::consts::PI * support * support),
            _ => 1.0 / weight.volume_integral(support, dimension),
        };
        Kernel { weight, support, norm }
    }
    /// `W(r)`.
    pub fn value(&self, r: f64) -> f64 {
        self.norm * self.weight.value(r, self.support)
    }
    /// `W'(r)`.
    pub fn derivative(&self, r: f64) -> f64 {
        self.norm * self.weight.derivative(r, self.support)
    }
    /// `W''(r)`.
    pub fn second_derivative(&self, r: f64) -> f64 {
        self.norm * self.weight.second_derivative(r, self.support)
    }
    /// `W'(r)/r`.
    pub fn derivative_over_r(&self, r: f64) -> f64 {
        self.norm * self.weight.derivative_over_r(r, self.support)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        #[derive(Debug)]
        struct Fd(Weight);
        impl WeightFunction for Fd {
            fn name(&self) -> String {
                "fd".into()
            }
            fn value(&self, r: f64, c: f64) -> f64 {
                self.0.value(r, c)
            }
        }
        for w in [Weight::Lucy, Weight::Power { s: 2.0 }, Weight::Power { s: 3.5 }] {
            let fd = Fd(w.clone());
            for r in [0.1, 0.3, 0.55, 0.8] {
                let (a, b) = (w.derivative(r, 1.0), fd.derivative(r, 1.0));
                assert!((a - b).abs() < 1e-6, "{w:?} r={r}: {a} vs {b}");
                let (a, b) = (w.second_derivative(r, 1.0), fd.second_derivative(r, 1.0));
                assert!((a - b).abs() < 1e-4, "{w:?} r={r}: {a} vs {b}");
                let d = w.derivative_over_r(r, 1.0) - w.derivative(r, 1.0) / r;
                assert!(d.abs() < 1e-12);
            }
        }
    }

    #[test]
    fn kernels_integrate_to_one() {
        for d in [2, 3] {
            let k = Kernel::new(Weight::Lucy, 1.3, d);
            let i = k.weight.volume_integral(1.3, d) * k.norm;
            assert!((i - 1.0).abs() < 1e-9, "D={d}: {i}");
        }
    }
}
