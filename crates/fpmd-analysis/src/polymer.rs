//! The statics of linear chains: mean-square bond length `⟨b²⟩`, end-to-end distance
//! `⟨R_ee²⟩` and radius of gyration `⟨R_g²⟩` for each chain length, and the
//! distribution of bond lengths, with block-averaged errors.
//!
//! Each sample unwraps every chain bond by bond with the minimum image (so a chain
//! may span the periodic box), then averages over the chains of each length: one
//! value per sample, whose series gives the mean and its error ([`ScalarSeries`]).
//! `R_g² = (1/N) Σ_i |r_i − r_cm|²`; `R_ee = r_N − r_1`.
//!
//! A phantom chain of harmonic springs `(k/2) b²` at kT has, exactly, `⟨b²⟩ = D kT/k`,
//! `⟨R_ee²⟩ = (N − 1)⟨b²⟩` and `⟨R_g²⟩ = ⟨b²⟩ (N² − 1)/(6N)` (docs/polymers.md).

use crate::blocks::{BlockSums, ScalarSeries, DEFAULT_MAX_BLOCKS};
use crate::SettingError;
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, VectorOps};
use fpmd_core::stats::Estimate;
use serde::{Deserialize, Serialize};
use std::io::Write;

/// The linear chains of a bond list between `n` particles: each chain's tags from
/// one end to the other (the end of lower tag first), in the order of their first
/// tags, and the number of bonded molecules that are not linear chains (branched or
/// ring-shaped), which are left out.
pub fn linear_chains(bonds: &[(u32, u32)], n: usize) -> (Vec<Vec<u32>>, usize) {
    let mut partners: Vec<Vec<u32>> = vec![vec![]; n];
    for &(a, b) in bonds {
        partners[a as usize].push(b);
        partners[b as usize].push(a);
    }
    let mut seen = vec![false; n];
    let mut chains = vec![];
    let mut other = 0;
    for start in 0..n {
        if seen[start] || partners[start].is_empty() {
            continue;
        }
        // The molecule of `start`, and whether it is a path.
        let mut members = vec![start as u32];
        seen[start] = true;
        let mut k = 0;
        while k < members.len() {
            for &q in &partners[members[k] as usize] {
                if !seen[q as usize] {
                    seen[q as usize] = true;
                    members.push(q);
                }
            }
            k += 1;
        }
        let ends: Vec<u32> = members
            .iter()
            .copied()
            .filter(|&m| partners[m as usize].len() == 1)
            .collect();
        let path = ends.len() == 2 && members.iter().all(|&m| partners[m as usize].len() <= 2);
        if !path {
            other += 1;
            continue;
        }
        let mut chain = vec![ends[0].min(ends[1])];
        let mut prev = u32::MAX;
        while chain.len() < members.len() {
            let here = *chain.last().unwrap();
            let next = partners[here as usize].iter().copied().find(|&q| q != prev).unwrap();
            prev = here;
            chain.push(next);
        }
        chains.push(chain);
    }
    chains.sort_by_key(|c| c[0]);
    (chains, other)
}

/// The settings of [`ChainStatics`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChainSettings {
    /// The largest bond length of the histogram.
    pub r_max: f64,
    /// Its bins.
    pub bins: usize,
}

/// The accumulator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChainStatics {
    settings: ChainSettings,
    /// The distinct chain lengths, ascending.
    lengths: Vec<usize>,
    /// The chains of each length.
    counts: Vec<usize>,
    b2: Vec<ScalarSeries>,
    ree2: Vec<ScalarSeries>,
    rg2: Vec<ScalarSeries>,
    /// The fraction of bonds in each bin, per sample.
    histogram: BlockSums,
    /// Bonds longer than r_max, over all samples.
    beyond: u64,
    samples: u64,
}

/// The finished statics.
#[derive(Clone, Debug)]
pub struct ChainResult {
    /// The chain lengths N.
    pub lengths: Vec<usize>,
    /// The chains of each length.
    pub counts: Vec<usize>,
    /// `⟨b²⟩` per length.
    pub b2: Vec<Estimate>,
    /// `⟨R_ee²⟩` per length.
    pub ree2: Vec<Estimate>,
    /// `⟨R_g²⟩` per length.
    pub rg2: Vec<Estimate>,
    /// Bin centres of the bond lengths.
    pub r: Vec<f64>,
    /// The probability density of the bond length, `∫ p(r) dr = 1` over all bonds.
    pub bond_density: Vec<Estimate>,
    /// The fraction of bond lengths beyond the histogram.
    pub beyond: f64,
    /// Samples.
    pub samples: u64,
}

impl ChainStatics {
    /// An accumulator for `chains` (see [`linear_chains`]).
    pub fn new(settings: ChainSettings, chains: &[Vec<u32>]) -> Result<Self, SettingError> {
        if !(settings.r_max.is_finite() && settings.r_max > 0.0) || settings.bins == 0 {
            return Err(SettingError(format!(
                "the bond-length histogram needs r_max > 0 and at least one bin, not {settings:?}"
            )));
        }
        if chains.is_empty() {
            return Err(SettingError("there are no linear chains to measure".into()));
        }
        let mut lengths: Vec<usize> = chains.iter().map(|c| c.len()).collect();
        lengths.sort_unstable();
        lengths.dedup();
        let counts = lengths
            .iter()
            .map(|&l| chains.iter().filter(|c| c.len() == l).count())
            .collect();
        let series = || lengths.iter().map(|_| ScalarSeries::new()).collect::<Vec<_>>();
        Ok(ChainStatics {
            histogram: BlockSums::new(settings.bins, 1, DEFAULT_MAX_BLOCKS),
            settings,
            counts,
            b2: series(),
            ree2: series(),
            rg2: series(),
            lengths,
            beyond: 0,
            samples: 0,
        })
    }

    /// The memory the accumulator holds for a histogram of `bins` and `lengths`
    /// distinct chain lengths.
    pub fn memory_bytes(bins: usize, lengths: usize) -> u64 {
        BlockSums::memory_bytes(bins) + 3 * lengths as u64 * BlockSums::memory_bytes(1)
    }

    /// Samples so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The distinct chain lengths, ascending.
    pub fn lengths(&self) -> &[usize] {
        &self.lengths
    }

    /// Sample the chains at `positions` (by tag); each chain's end-to-end vector, in
    /// the order of `chains`.
    pub fn sample<D: Dim>(
        &mut self,
        sim_box: &SimBox<D>,
        positions: &[D::Vector],
        chains: &[Vec<u32>],
    ) -> Vec<D::Vector> {
        let nl = self.lengths.len();
        let (mut b2, mut ree2, mut rg2) = (vec![0.0; nl], vec![0.0; nl], vec![0.0; nl]);
        let bins = self.settings.bins;
        let width = self.settings.r_max / bins as f64;
        let mut hist = vec![0.0; bins];
        let mut bonds = 0usize;
        let mut at: Vec<D::Vector> = vec![];
        let mut ends = Vec::with_capacity(chains.len());
        for chain in chains {
            let l = self
                .lengths
                .binary_search(&chain.len())
                .expect("a chain of a known length");
            at.clear();
            at.push(D::Vector::zero());
            for w in chain.windows(2) {
                let (d, _) = sim_box.minimum_image_sheared(positions[w[1] as usize] - positions[w[0] as usize]);
                let r2 = d.dot(d);
                b2[l] += r2;
                let bin = (r2.sqrt() / width) as usize;
                if bin < bins {
                    hist[bin] += 1.0;
                } else {
                    self.beyond += 1;
                }
                bonds += 1;
                let last = *at.last().unwrap();
                at.push(last + d);
            }
            let end = *at.last().unwrap();
            ends.push(end);
            ree2[l] += end.dot(end);
            let n = at.len() as f64;
            let mean = at.iter().fold(D::Vector::zero(), |s, &x| s + x) * (1.0 / n);
            rg2[l] += at.iter().map(|&x| (x - mean).dot(x - mean)).sum::<f64>() / n;
        }
        for l in 0..nl {
            let (c, n) = (self.counts[l] as f64, self.lengths[l] as f64);
            self.b2[l].push(b2[l] / (c * (n - 1.0)));
            self.ree2[l].push(ree2[l] / c);
            self.rg2[l].push(rg2[l] / c);
        }
        let (s, w) = self.histogram.next_unit();
        for k in 0..bins {
            s[k] += hist[k] / bonds as f64;
            w[k] += 1.0;
        }
        self.samples += 1;
        ends
    }

    /// The results.
    pub fn finish(&self) -> ChainResult {
        let width = self.settings.r_max / self.settings.bins as f64;
        let bonds_per_sample: usize = self.lengths.iter().zip(&self.counts).map(|(l, c)| (l - 1) * c).sum();
        let curves = self.histogram.curves().map(|h| h.iter().map(|f| f / width).collect());
        ChainResult {
            lengths: self.lengths.clone(),
            counts: self.counts.clone(),
            b2: self.b2.iter().map(|s| s.estimate()).collect(),
            ree2: self.ree2.iter().map(|s| s.estimate()).collect(),
            rg2: self.rg2.iter().map(|s| s.estimate()).collect(),
            r: (0..self.settings.bins).map(|k| (k as f64 + 0.5) * width).collect(),
            bond_density: curves.components(),
            beyond: self.beyond as f64 / (bonds_per_sample as f64 * self.samples.max(1) as f64),
            samples: self.samples,
        }
    }
}

impl ChainResult {
    /// The statics per chain length: `N,chains,b2,b2_err,ree2,ree2_err,rg2,rg2_err`.
    pub fn write_csv(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "N,chains,b2,b2_err,ree2,ree2_err,rg2,rg2_err")?;
        for k in 0..self.lengths.len() {
            let (b, e, g) = (&self.b2[k], &self.ree2[k], &self.rg2[k]);
            writeln!(
                w,
                "{},{},{},{},{},{},{},{}",
                self.lengths[k], self.counts[k], b.mean, b.stderr, e.mean, e.stderr, g.mean, g.stderr
            )?;
        }
        Ok(())
    }

    /// The bond-length density: `r,p,p_err`.
    pub fn write_bond_csv(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "r,p,p_err")?;
        for (r, p) in self.r.iter().zip(&self.bond_density) {
            writeln!(w, "{r},{},{}", p.mean, p.stderr)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fpmd_core::math::{Vect, D3};

    #[test]
    fn chains_are_found_in_order_and_other_molecules_counted() {
        // 0-1-2 given out of order, 5-4-3 reversed, a ring 6-7-8, a star 9-(10, 11, 12).
        let bonds = [
            (1, 2),
            (0, 1),
            (5, 4),
            (3, 4),
            (6, 7),
            (7, 8),
            (8, 6),
            (9, 10),
            (9, 11),
            (9, 12),
        ];
        let (chains, other) = linear_chains(&bonds, 14);
        assert_eq!(chains, vec![vec![0, 1, 2], vec![3, 4, 5]]);
        assert_eq!(other, 2);
    }

    #[test]
    fn a_straight_chain_across_the_box_has_its_exact_sizes() {
        // Four beads 0.5 apart along x, crossing the periodic face at x = 2.
        let b = SimBox::<D3>::new(Vect([2.0, 2.0, 2.0]), [true; 3]);
        let x = |v: f64| Vect([v.rem_euclid(2.0), 1.0, 1.0]);
        let positions = [x(1.25), x(1.75), x(2.25), x(2.75)];
        let chains = vec![vec![0, 1, 2, 3]];
        let settings = ChainSettings { r_max: 1.0, bins: 4 };
        let mut s = ChainStatics::new(settings, &chains).unwrap();
        s.sample(&b, &positions, &chains);
        let r = s.finish();
        assert!((r.b2[0].mean - 0.25).abs() < 1e-12);
        assert!((r.ree2[0].mean - 2.25).abs() < 1e-12);
        // R_g² of four points 0.5 apart: (0.75² + 0.25²)·2/4.
        assert!((r.rg2[0].mean - 0.3125).abs() < 1e-12);
        // Every bond in the bin [0.5, 0.75): a density of 1/0.25.
        assert_eq!(r.bond_density[2].mean, 4.0);
        assert_eq!(r.beyond, 0.0);
    }
}
