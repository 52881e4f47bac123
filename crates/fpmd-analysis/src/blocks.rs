//! Streaming block sums: bounded memory, block-averaged errors of any functional.
//!
//! A run is cut into consecutive blocks of `L` samples. Each block keeps, for every
//! component k of the measured vector, a sum `S_bk` and a weight `W_bk` (a count, a
//! mass, a number of degrees of freedom), so that the block estimate is the ratio
//! `x_bk = S_bk / W_bk` and the run estimate is `x_k = Σ_b S_bk / Σ_b W_bk`. When the
//! number of blocks reaches its maximum, neighbouring blocks are merged in pairs and
//! `L` doubles, so memory stays bounded (at most `max_blocks` blocks) whatever the
//! length of the run, and the state can be checkpointed and resumed exactly.
//!
//! The standard error of a functional `f` of the estimate (a component, an integral,
//! a fitted slope) is that of the mean of `f(x_b)` over the complete blocks, from
//! [`fpmd_core::stats::block_average`] (Flyvbjerg & Petersen, J. Chem. Phys. 91, 461
//! (1989)), which further merges blocks and keeps the largest estimate, so that
//! correlations between neighbouring blocks are not ignored. The value reported is
//! `f(x)` of the whole run.

use fpmd_core::stats::{block_average, Estimate};
use serde::{Deserialize, Serialize};

/// Default bound on the number of blocks: between 128 and 256 complete blocks once
/// the run is long enough, so that [`block_average`] sees four levels.
pub const DEFAULT_MAX_BLOCKS: usize = 256;

/// Sums and weights per block of a vector-valued series, fed one sample ("unit") at a
/// time; bounded memory by merging blocks in pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockSums {
    width: usize,
    block_len: u64,
    max_blocks: usize,
    units: u64,
    sums: Vec<f64>,
    weights: Vec<f64>,
}

impl BlockSums {
    /// The most bytes the sums of `width` components take with the default bound on
    /// the number of blocks (sums and weights of every block, and one block more
    /// while two are merged), saturating.
    pub fn memory_bytes(width: usize) -> u64 {
        (width as u64).saturating_mul(2 * 8 * (DEFAULT_MAX_BLOCKS as u64 + 1))
    }

    /// `width` components, blocks of `initial_block_len` units (doubling as needed), at
    /// most `max_blocks` blocks (even, at least 4).
    pub fn new(width: usize, initial_block_len: u64, max_blocks: usize) -> Self {
        assert!(
            max_blocks >= 4 && max_blocks.is_multiple_of(2),
            "max_blocks must be even and at least 4"
        );
        BlockSums {
            width,
            block_len: initial_block_len.max(1),
            max_blocks,
            units: 0,
            sums: Vec::new(),
            weights: Vec::new(),
        }
    }

    /// The number of components.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The number of units (samples) started so far.
    pub fn units(&self) -> u64 {
        self.units
    }

    /// Start the next unit and return the sums and weights of the block it falls in,
    /// to which the caller adds its contributions.
    pub fn next_unit(&mut self) -> (&mut [f64], &mut [f64]) {
        if self.units / self.block_len == self.max_blocks as u64 {
            self.merge_pairs();
        }
        let b = (self.units / self.block_len) as usize;
        if b * self.width == self.sums.len() {
            self.sums.resize((b + 1) * self.width, 0.0);
            self.weights.resize((b + 1) * self.width, 0.0);
        }
        self.units += 1;
        let range = b * self.width..(b + 1) * self.width;
        (&mut self.sums[range.clone()], &mut self.weights[range])
    }

    fn merge_pairs(&mut self) {
        let w = self.width;
        let half = self.max_blocks / 2;
        for b in 0..half {
            for k in 0..w {
                self.sums[b * w + k] = self.sums[2 * b * w + k] + self.sums[(2 * b + 1) * w + k];
                self.weights[b * w + k] = self.weights[2 * b * w + k] + self.weights[(2 * b + 1) * w + k];
            }
        }
        self.sums.truncate(half * w);
        self.weights.truncate(half * w);
        self.block_len *= 2;
    }

    /// The run estimate and the estimates of the complete blocks.
    pub fn curves(&self) -> BlockCurves {
        let w = self.width;
        let nblocks = self.sums.len() / w.max(1);
        let mut sum = vec![0.0; w];
        let mut weight = vec![0.0; w];
        for b in 0..nblocks {
            for k in 0..w {
                sum[k] += self.sums[b * w + k];
                weight[k] += self.weights[b * w + k];
            }
        }
        let ratio = |s: f64, wt: f64| if wt > 0.0 { s / wt } else { f64::NAN };
        let mean = (0..w).map(|k| ratio(sum[k], weight[k])).collect();
        let complete = ((self.units / self.block_len) as usize).min(nblocks);
        let blocks = (0..complete)
            .map(|b| {
                (0..w)
                    .map(|k| ratio(self.sums[b * w + k], self.weights[b * w + k]))
                    .collect()
            })
            .collect();
        BlockCurves {
            mean,
            blocks,
            samples: self.units as usize,
        }
    }
}

/// A run estimate of a vector of quantities together with the estimates of the
/// complete blocks, from which the error of any functional follows.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlockCurves {
    /// The estimate over the whole run (NaN where a component never had weight).
    pub mean: Vec<f64>,
    /// The estimates of each complete block, in time order.
    pub blocks: Vec<Vec<f64>>,
    /// The number of samples of the run.
    pub samples: usize,
}

impl BlockCurves {
    /// Component `k` with its block error.
    pub fn component(&self, k: usize) -> Estimate {
        self.functional(|x| x[k])
    }

    /// The curves transformed by `f` (applied to the run estimate and to each block),
    /// e.g. a running integral, for the errors of every component of the result.
    pub fn map(&self, f: impl Fn(&[f64]) -> Vec<f64>) -> BlockCurves {
        BlockCurves {
            mean: f(&self.mean),
            blocks: self.blocks.iter().map(|b| f(b)).collect(),
            samples: self.samples,
        }
    }

    /// Every component with its block error.
    pub fn components(&self) -> Vec<Estimate> {
        (0..self.mean.len()).map(|k| self.component(k)).collect()
    }

    /// `f` of the run estimate, with the standard error of `f` over blocks. Blocks where
    /// `f` is not finite (e.g. an empty bin) are left out of the error.
    pub fn functional(&self, f: impl Fn(&[f64]) -> f64) -> Estimate {
        let per_block: Vec<f64> = self.blocks.iter().map(|b| f(b)).filter(|v| v.is_finite()).collect();
        Estimate {
            mean: f(&self.mean),
            stderr: block_average(&per_block).stderr,
            samples: self.samples,
        }
    }
}

/// A streamed scalar series (e.g. `Π_xy` under shear), its mean and block error in
/// bounded memory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalarSeries {
    blocks: BlockSums,
}

impl Default for ScalarSeries {
    fn default() -> Self {
        Self::new()
    }
}

impl ScalarSeries {
    /// An empty series.
    pub fn new() -> Self {
        ScalarSeries {
            blocks: BlockSums::new(1, 1, DEFAULT_MAX_BLOCKS),
        }
    }

    /// Add one sample.
    pub fn push(&mut self, x: f64) {
        let (s, w) = self.blocks.next_unit();
        s[0] += x;
        w[0] += 1.0;
    }

    /// The mean and its block-averaged standard error.
    ///
    /// ```
    /// use fpmd_analysis::blocks::ScalarSeries;
    /// let mut s = ScalarSeries::new();
    /// for x in [1.0, 2.0, 3.0, 4.0] {
    ///     s.push(x);
    /// }
    /// assert_eq!(s.estimate().mean, 2.5);
    /// ```
    pub fn estimate(&self) -> Estimate {
        self.blocks.curves().component(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merging_keeps_the_run_mean_and_bounds_memory() {
        let mut b = BlockSums::new(2, 1, 8);
        let n = 1000;
        for i in 0..n {
            let (s, w) = b.next_unit();
            s[0] += i as f64;
            w[0] += 1.0;
            s[1] += 2.0 * i as f64;
            w[1] += 2.0;
        }
        assert!(b.sums.len() <= 8 * 2);
        let c = b.curves();
        let exact = (n - 1) as f64 / 2.0;
        assert!((c.mean[0] - exact).abs() < 1e-9);
        assert!((c.mean[1] - exact).abs() < 1e-9);
        // Blocks are complete, equal in length and in time order.
        assert!(c.blocks.len() >= 4);
        assert!(c.blocks.windows(2).all(|p| p[0][0] < p[1][0]));
    }

    #[test]
    fn series_error_is_that_of_independent_samples() {
        // Alternating ±1: blocks of two are exact, so the error is at most the naive one.
        let mut s = ScalarSeries::new();
        for i in 0..512 {
            s.push(if i % 2 == 0 { 1.0 } else { -1.0 });
        }
        let e = s.estimate();
        assert_eq!(e.mean, 0.0);
        assert!(e.stderr <= 1.0 / (511.0f64).sqrt() * 1.001);
    }
}
