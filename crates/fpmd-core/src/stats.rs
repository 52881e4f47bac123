//! Means and standard errors of correlated time series by block averaging
//! (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461 (1989)).
//!
//! The series is halved repeatedly by averaging neighbouring pairs; at each level the
//! naive standard error of the block means is computed. Once blocks are longer than
//! the correlation time the estimate reaches a plateau. We report the largest
//! estimate over the levels that still have at least 16 blocks: a conservative
//! reading of the plateau that never falls below the naive (uncorrelated) error.

use serde::Serialize;

/// A mean with its standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// The mean.
    pub mean: f64,
    /// The standard error of the mean (NaN with fewer than 2 samples).
    pub stderr: f64,
    /// The number of samples.
    pub samples: usize,
}

/// The mean of `x` and its block-averaged standard error.
///
/// ```
/// use fpmd_core::stats::block_average;
/// let e = block_average(&[1.0, 2.0, 3.0, 4.0]);
/// assert_eq!(e.mean, 2.5);
/// ```
pub fn block_average(x: &[f64]) -> Estimate {
    let n = x.len();
    let mean = if n == 0 {
        f64::NAN
    } else {
        x.iter().sum::<f64>() / n as f64
    };
    if n < 2 {
        return Estimate {
            mean,
            stderr: f64::NAN,
            samples: n,
        };
    }
    let mut blocks: Vec<f64> = x.to_vec();
    let mut best = naive_stderr(&blocks);
    while blocks.len() >= 32 {
        blocks = blocks.chunks_exact(2).map(|p| 0.5 * (p[0] + p[1])).collect();
        best = best.max(naive_stderr(&blocks));
    }
    Estimate {
        mean,
        stderr: best,
        samples: n,
    }
}

fn naive_stderr(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
    (var / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Rng, Stream};

    #[test]
    fn correlated_series_gets_the_right_error() {
        // AR(1) with φ = 0.9 and unit innovations: the variance of the mean of n
        // samples is (1/(1-φ)²)/n for large n; check the estimate within 25 %.
        let rng = Rng::new(3, Stream::PairNoise);
        let phi = 0.9;
        let n = 1 << 16;
        let mut x = vec![0.0; n];
        let mut v = 0.0;
        for (k, xk) in x.iter_mut().enumerate() {
            v = phi * v + rng.particle_normals(k as u64, 0, 0, 0)[0];
            *xk = v;
        }
        let e = block_average(&x);
        let exact = (1.0 / ((1.0 - phi) * (1.0 - phi)) / n as f64).sqrt();
        assert!((e.stderr / exact - 1.0).abs() < 0.25, "{} vs {}", e.stderr, exact);
        // And the naive error would be far too small.
        assert!(naive_stderr(&x) < 0.5 * exact);
    }
}
