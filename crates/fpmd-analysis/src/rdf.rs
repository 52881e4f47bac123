//! The radial distribution function g(r) (Allen & Tildesley, *Computer Simulation of
//! Liquids*, 2nd ed., §8.2).
//!
//! For N particles in a periodic box of volume V, with `h_k` the number of unordered
//! pairs at minimum-image distance `r ∈ [r_k, r_k + Δr)` (`Δr = r_max / nbins`),
//!
//! ```text
//! g(r_k + Δr/2) = 2 h_k / (N (N - 1) / V × V_k),
//! V_k = (4π/3) (r_{k+1}³ - r_k³) in 3D,   π (r_{k+1}² - r_k²) in 2D,
//! ```
//!
//! the ideal-gas shell volume: with the pair density `(N - 1)/V`, uniform random
//! points give g = 1 exactly on average for any N. The running coordination number is
//! `n(r) = ((N - 1)/V) Σ_{r_k < r} g_k V_k`, the mean number of neighbours closer than r.
//! For types a ≠ b the partial function is `g_ab = h_ab / (N_a N_b / V × V_k)`, and
//! `g_aa = 2 h_aa / (N_a (N_a - 1) / V × V_k)`.
//!
//! Pairs are found with a cell list of cells at least `r_max` wide (O(N) per sample),
//! distances with [`SimBox::minimum_image`]; so every axis must be periodic and
//! `r_max ≤ L/2`. The neighbour cells assume unshifted periodic images (no
//! Lees–Edwards offset). Errors: per-sample g(r) averaged in blocks of samples.

use crate::blocks::{BlockCurves, BlockSums, DEFAULT_MAX_BLOCKS};
use crate::{write_table, Estimate, SettingError};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, VectorOps};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::marker::PhantomData;

/// What to measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RdfSettings {
    /// The largest distance (at most half the shortest box edge).
    pub r_max: f64,
    /// The number of distance bins.
    pub nbins: usize,
    /// The number of particle types for the partial functions g_ab (1: the total only).
    pub types: usize,
}

/// The streaming radial distribution function.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Rdf<D: Dim> {
    settings: RdfSettings,
    pair_density: f64,
    blocks: BlockSums,
    #[serde(skip)]
    _dim: PhantomData<D>,
}

/// The ideal-gas volume of the shell `[r0, r1)` in dimension d.
pub fn shell_volume(d: usize, r0: f64, r1: f64) -> f64 {
    match d {
        2 => PI * (r1 * r1 - r0 * r0),
        3 => 4.0 / 3.0 * PI * (r1.powi(3) - r0.powi(3)),
        _ => panic!("dimension {d}: only 2 and 3"),
    }
}

/// The index of the unordered type pair (a, b), a ≤ b, among `types` types.
fn pair_index(a: usize, b: usize, types: usize) -> usize {
    let (a, b) = if a <= b { (a, b) } else { (b, a) };
    a * (2 * types - a + 1) / 2 + (b - a)
}

fn check_box<D: Dim>(r_max: f64, sim_box: &SimBox<D>) -> Result<(), SettingError> {
    for k in 0..D::D {
        if !sim_box.periodic[k] {
            return Err(SettingError(format!(
                "rdf: axis {k} is not periodic; g(r) needs a periodic box"
            )));
        }
        if r_max > 0.5 * sim_box.lengths[k] {
            return Err(SettingError(format!(
                "rdf.r_max = {r_max}: must be at most half the box edge {} along axis {k}",
                sim_box.lengths[k]
            )));
        }
    }
    Ok(())
}

impl<D: Dim> Rdf<D> {
    /// The bytes that a g(r) of `nbins` bins and `types` types will come to hold, with
    /// the histogram of one sample, saturating (the sorted copy of the positions that a
    /// sample makes is part of the particles' own estimate).
    pub fn memory_bytes(nbins: usize, types: usize) -> u64 {
        let width = nbins.saturating_mul(1usize.saturating_add(Self::partials(types)));
        BlockSums::memory_bytes(width).saturating_add((width as u64).saturating_mul(8))
    }

    /// A g(r) measurement in this box.
    pub fn new(settings: RdfSettings, sim_box: &SimBox<D>) -> Result<Self, SettingError> {
        if !(settings.r_max > 0.0 && settings.r_max.is_finite()) {
            return Err(SettingError(format!(
                "rdf.r_max = {}: must be positive",
                settings.r_max
            )));
        }
        if settings.nbins == 0 {
            return Err(SettingError("rdf.nbins = 0: must be at least 1".into()));
        }
        if settings.types == 0 {
            return Err(SettingError("rdf.types = 0: must be at least 1".into()));
        }
        check_box(settings.r_max, sim_box)?;
        let width = settings.nbins * (1 + Self::partials(settings.types));
        Ok(Rdf {
            settings,
            pair_density: 0.0,
            blocks: BlockSums::new(width, 1, DEFAULT_MAX_BLOCKS),
            _dim: PhantomData,
        })
    }

    fn partials(types: usize) -> usize {
        if types > 1 {
            types * (types + 1) / 2
        } else {
            0
        }
    }

    /// The number of samples so far.
    pub fn samples(&self) -> u64 {
        self.blocks.units()
    }

    /// Add one configuration. `types` (one per particle, below `settings.types`) is
    /// needed for the partial functions.
    pub fn sample(&mut self, sim_box: &SimBox<D>, positions: &[D::Vector], types: Option<&[u32]>) {
        if let Err(e) = check_box(self.settings.r_max, sim_box) {
            panic!("{e}");
        }
        let ntypes = self.settings.types;
        let npartial = Self::partials(ntypes);
        let types = if npartial > 0 {
            let t = types.expect("rdf: particle types needed for the partial g(r)");
            assert_eq!(t.len(), positions.len(), "rdf: one type per particle");
            Some(t)
        } else {
            None
        };
        let nbins = self.settings.nbins;
        let hist = pair_histogram(sim_box, positions, types, &self.settings, npartial);

        let n = positions.len() as f64;
        let volume = sim_box.volume();
        let d = D::D;
        let dr = self.settings.r_max / nbins as f64;
        self.pair_density = (n - 1.0) / volume;
        let mut counts = vec![0.0; ntypes];
        if let Some(t) = types {
            for &ty in t {
                counts[ty as usize] += 1.0;
            }
        }
        let (sums, weights) = self.blocks.next_unit();
        for k in 0..nbins {
            let shell = shell_volume(d, k as f64 * dr, (k + 1) as f64 * dr);
            if n >= 2.0 {
                sums[k] += 2.0 * hist[k] / (n * (n - 1.0) / volume * shell);
                weights[k] += 1.0;
            }
            if npartial == 0 {
                continue;
            }
            for a in 0..ntypes {
                for b in a..ntypes {
                    let p = pair_index(a, b, ntypes);
                    let ideal = if a == b {
                        counts[a] * (counts[a] - 1.0) / 2.0
                    } else {
                        counts[a] * counts[b]
                    };
                    if ideal > 0.0 {
                        let at = (1 + p) * nbins + k;
                        sums[at] += hist[at] / (ideal / volume * shell);
                        weights[at] += 1.0;
                    }
                }
            }
        }
    }

    /// g(r) with its errors.
    pub fn finish(&self) -> RdfResult {
        let nbins = self.settings.nbins;
        let ntypes = self.settings.types;
        let dr = self.settings.r_max / nbins as f64;
        let curves = self.blocks.curves();
        let all = curves.components();
        let mut partial = Vec::new();
        if Self::partials(ntypes) > 0 {
            for a in 0..ntypes {
                for b in a..ntypes {
                    let o = (1 + pair_index(a, b, ntypes)) * nbins;
                    partial.push(PartialRdf {
                        types: (a as u32, b as u32),
                        g: all[o..o + nbins].to_vec(),
                    });
                }
            }
        }
        RdfResult {
            dimension: D::D,
            bin_width: dr,
            r: (0..nbins).map(|k| (k as f64 + 0.5) * dr).collect(),
            g: all[..nbins].to_vec(),
            partial,
            pair_density: self.pair_density,
            blocks: curves,
        }
    }
}

/// Pair counts per bin: the total in `[0, nbins)`, then each type pair.
fn pair_histogram<D: Dim>(
    sim_box: &SimBox<D>,
    positions: &[D::Vector],
    types: Option<&[u32]>,
    settings: &RdfSettings,
    npartial: usize,
) -> Vec<f64> {
    let d = D::D;
    let nbins = settings.nbins;
    let r_max = settings.r_max;
    let r_max2 = r_max * r_max;
    let inv_dr = nbins as f64 / r_max;

    // Cells at least r_max wide, so every pair closer than r_max is in neighbouring cells.
    let mut ncell = [1usize; 3];
    for k in 0..d {
        ncell[k] = ((sim_box.lengths[k] / r_max).floor() as usize).max(1);
    }
    let total_cells: usize = ncell[..d].iter().product();
    let cell_of = |x: &D::Vector| {
        let mut c = 0;
        for k in (0..d).rev() {
            let l = sim_box.lengths[k];
            let u = x[k].rem_euclid(l) / l;
            c = c * ncell[k] + ((u * ncell[k] as f64) as usize).min(ncell[k] - 1);
        }
        c
    };
    let cells: Vec<usize> = positions.iter().map(cell_of).collect();
    let mut start = vec![0usize; total_cells + 1];
    for &c in &cells {
        start[c + 1] += 1;
    }
    for c in 0..total_cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut sorted = vec![D::Vector::zero(); positions.len()];
    let mut sorted_types = vec![0u32; positions.len()];
    for (i, &c) in cells.iter().enumerate() {
        sorted[fill[c]] = positions[i];
        if let Some(t) = types {
            sorted_types[fill[c]] = t[i];
        }
        fill[c] += 1;
    }

    let mut hist = vec![0.0; nbins * (1 + npartial)];
    let ntypes = settings.types;
    let mut count = |xa: D::Vector, xb: D::Vector, ta: u32, tb: u32| {
        let rij = sim_box.minimum_image(xa - xb);
        let r2 = rij.dot(rij);
        if r2 < r_max2 {
            let k = ((r2.sqrt() * inv_dr) as usize).min(nbins - 1);
            hist[k] += 1.0;
            if npartial > 0 {
                hist[(1 + pair_index(ta as usize, tb as usize, ntypes)) * nbins + k] += 1.0;
            }
        }
    };
    let mut neighbours = Vec::with_capacity(27);
    for c in 0..total_cells {
        // The cell's coordinates, then its distinct neighbours (fewer than 3^d when an
        // axis has fewer than three cells).
        let mut coord = [0usize; 3];
        let mut rest = c;
        for k in 0..d {
            coord[k] = rest % ncell[k];
            rest /= ncell[k];
        }
        neighbours.clear();
        for offset in 0..3usize.pow(d as u32) {
            let mut o = offset;
            let mut idx = 0;
            let mut stride = 1;
            for k in 0..d {
                let shift = o % 3;
                o /= 3;
                let ck = (coord[k] + ncell[k] + shift - 1) % ncell[k];
                idx += ck * stride;
                stride *= ncell[k];
            }
            neighbours.push(idx);
        }
        neighbours.sort_unstable();
        neighbours.dedup();
        for &c2 in neighbours.iter().filter(|&&c2| c2 >= c) {
            for a in start[c]..start[c + 1] {
                let b0 = if c2 == c { a + 1 } else { start[c2] };
                for b in b0..start[c2 + 1] {
                    count(sorted[a], sorted[b], sorted_types[a], sorted_types[b]);
                }
            }
        }
    }
    hist
}

/// A partial radial distribution function.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartialRdf {
    /// The type pair (a ≤ b).
    pub types: (u32, u32),
    /// `g_ab` per bin.
    pub g: Vec<Estimate>,
}

/// g(r), from [`Rdf::finish`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RdfResult {
    /// The dimension d.
    pub dimension: usize,
    /// The bin width Δr.
    pub bin_width: f64,
    /// The bin centres.
    pub r: Vec<f64>,
    /// g(r) of all particles.
    pub g: Vec<Estimate>,
    /// The partial functions, when several types were asked for.
    pub partial: Vec<PartialRdf>,
    /// `(N - 1)/V` of the last sample.
    pub pair_density: f64,
    /// The run and per-block histograms (total first, then the partials).
    pub blocks: BlockCurves,
}

impl RdfResult {
    /// The mean number of neighbours at distances in `[r_min, r_max)` (bins whose
    /// centres lie there): `((N - 1)/V) Σ g_k V_k`.
    pub fn coordination(&self, r_min: f64, r_max: f64) -> Estimate {
        let bins: Vec<usize> = (0..self.r.len())
            .filter(|&k| self.r[k] >= r_min && self.r[k] < r_max)
            .collect();
        let shells = self.shells();
        let rho = self.pair_density;
        self.blocks
            .functional(|g| bins.iter().map(|&k| rho * g[k] * shells[k]).sum())
    }

    fn shells(&self) -> Vec<f64> {
        let dr = self.bin_width;
        (0..self.r.len())
            .map(|k| shell_volume(self.dimension, k as f64 * dr, (k + 1) as f64 * dr))
            .collect()
    }

    /// Write the table as CSV: `r, g, g_err, n, n_err` (n: the running coordination
    /// number at the bin's outer edge), then `g_a_b, g_a_b_err` per type pair.
    pub fn write_csv<W: std::io::Write>(&self, w: W) -> std::io::Result<()> {
        let mut columns: Vec<String> = ["r", "g", "g_err", "n", "n_err"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        for p in &self.partial {
            columns.push(format!("g_{}_{}", p.types.0, p.types.1));
            columns.push(format!("g_{}_{}_err", p.types.0, p.types.1));
        }
        let shells = self.shells();
        let rho = self.pair_density;
        let nbins = self.r.len();
        let running = self
            .blocks
            .map(|g| {
                let mut acc = 0.0;
                (0..nbins)
                    .map(|k| {
                        acc += rho * g[k] * shells[k];
                        acc
                    })
                    .collect()
            })
            .components();
        let rows: Vec<Vec<f64>> = (0..nbins)
            .map(|k| {
                let mut row = vec![
                    self.r[k],
                    self.g[k].mean,
                    self.g[k].stderr,
                    running[k].mean,
                    running[k].stderr,
                ];
                for p in &self.partial {
                    row.push(p.g[k].mean);
                    row.push(p.g[k].stderr);
                }
                row
            })
            .collect();
        write_table(w, &columns, &rows)
    }
}
/// The first peak of g(r): the bin of the largest g, refined by the parabola through
/// it and its two neighbours; returns (position, height).
pub fn first_peak(g: &[f64], r: &[f64], dr: f64) -> (f64, f64) {
    let Some(k) = (0..g.len())
        .filter(|&k| g[k].is_finite())
        .max_by(|&a, &b| g[a].total_cmp(&g[b]))
    else {
        return (f64::NAN, f64::NAN);
    };
    if k == 0 || k + 1 >= g.len() {
        return (r[k], g[k]);
    }
    let (a, b, c) = (g[k - 1], g[k], g[k + 1]);
    let curvature = a - 2.0 * b + c;
    if curvature.is_nan() || curvature >= 0.0 {
        return (r[k], b);
    }
    let shift = 0.5 * (a - c) / curvature;
    (r[k] + shift * dr, b - 0.25 * (a - c) * shift)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_of_a_parabola_is_found_between_bins() {
        let dr = 0.1;
        let r: Vec<f64> = (0..20).map(|k| (k as f64 + 0.5) * dr).collect();
        let g: Vec<f64> = r.iter().map(|&x| 2.0 - (x - 0.87) * (x - 0.87)).collect();
        let (at, height) = first_peak(&g, &r, dr);
        assert!(
            (at - 0.87).abs() < 1e-12 && (height - 2.0).abs() < 1e-12,
            "{at} {height}"
        );
    }
}
