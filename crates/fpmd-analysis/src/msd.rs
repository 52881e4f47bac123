//! Mean-square displacement and self-diffusion from its slope (Einstein relation;
//! Allen & Tildesley, *Computer Simulation of Liquids*, 2nd ed., eq. 2.117).
//!
//! From unwrapped positions `r_i(t)` (supplied by the caller: wrapped position plus
//! image times box length), sampled every `Δ`, with time origins every `k` samples,
//!
//! ```text
//! MSD(t_l) = ⟨|r_i(t0 + t_l) - r_i(t0)|²⟩_{i, t0},   l = 0..=max_lag,
//! ```
//!
//! and the self-diffusion coefficient from an unweighted least-squares fit of
//!
//! ```text
//! MSD(t) = 2 d D_s t + c
//! ```
//!
//! over a window of lags (by default the second half, `max_lag/2..=max_lag`, past the
//! ballistic regime when `max_lag` is chosen well). Errors: as in
//! [`crate::correlation`], each displacement belongs to the block of its later time;
//! the fit is repeated block by block for the error of `D_s`.

use crate::blocks::{BlockCurves, BlockSums, DEFAULT_MAX_BLOCKS};
use crate::correlation::{CorrelationSettings, OriginRing};
use crate::{write_table, Estimate, SettingError};
use fpmd_core::math::Dim;
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;
use std::ops::RangeInclusive;

/// The streaming mean-square displacement of `particles` particles.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Msd<D: Dim> {
    settings: CorrelationSettings,
    particles: usize,
    samples: u64,
    origins: OriginRing,
    blocks: BlockSums,
    #[serde(skip)]
    _dim: PhantomData<D>,
}

impl<D: Dim> Msd<D> {
    /// The bytes that [`Msd::new`] with these arguments will come to hold, saturating.
    pub fn memory_bytes(particles: usize, settings: &CorrelationSettings) -> u64 {
        let width = particles.saturating_mul(D::D);
        OriginRing::memory_bytes(width, settings.max_lag, settings.origin_every)
            .saturating_add(BlockSums::memory_bytes(settings.max_lag.saturating_add(1)))
    }

    /// The MSD of `particles` particles on this time grid.
    pub fn new(particles: usize, settings: CorrelationSettings) -> Result<Self, SettingError> {
        settings.check("msd")?;
        if particles == 0 {
            return Err(SettingError("msd: no particles".into()));
        }
        let max_lag = settings.max_lag;
        Ok(Msd {
            origins: OriginRing::new(particles * D::D, max_lag, settings.origin_every),
            blocks: BlockSums::new(max_lag + 1, max_lag as u64 + 1, DEFAULT_MAX_BLOCKS),
            settings,
            particles,
            samples: 0,
            _dim: PhantomData,
        })
    }

    /// The number of samples so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Add the unwrapped positions at the next sample time, in a fixed particle order.
    pub fn sample(&mut self, unwrapped: &[D::Vector]) {
        assert_eq!(unwrapped.len(), self.particles, "msd: one position per particle");
        let d = D::D;
        let t = self.samples;
        self.origins.offer(t, |o| {
            for (i, r) in unwrapped.iter().enumerate() {
                for k in 0..d {
                    o[i * d + k] = r[k];
                }
            }
        });
        let (sums, weights) = self.blocks.next_unit();
        let n = self.particles as f64;
        self.origins.for_each(t, |lag, o| {
            let mut s = 0.0;
            for (i, r) in unwrapped.iter().enumerate() {
                for k in 0..d {
                    let dx = r[k] - o[i * d + k];
                    s += dx * dx;
                }
            }
            sums[lag] += s;
            weights[lag] += n;
        });
        self.samples += 1;
    }

    /// The mean-square displacement with its errors.
    pub fn finish(&self) -> MsdResult {
        let curves = self.blocks.curves();
        MsdResult {
            interval: self.settings.interval,
            dimension: D::D,
            msd: curves.components(),
            blocks: curves,
        }
    }
}

/// The mean-square displacement, from [`Msd::finish`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MsdResult {
    /// The time between samples Δ.
    pub interval: f64,
    /// The dimension d.
    pub dimension: usize,
    /// `MSD(t_l)`, l = 0..=max_lag.
    pub msd: Vec<Estimate>,
    /// The run and per-block curves.
    pub blocks: BlockCurves,
}

/// A straight-line fit `MSD = 2 d D_s t + c`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiffusionFit {
    /// The self-diffusion coefficient `D_s`.
    pub coefficient: Estimate,
    /// The intercept `c`.
    pub intercept: Estimate,
    /// The lags fitted.
    pub lags: (usize, usize),
}

/// Unweighted least squares `y = a t + b` on `lags`; returns (a, b).
pub(crate) fn line(y: &[f64], lags: &RangeInclusive<usize>, interval: f64) -> (f64, f64) {
    let n = (lags.end() - lags.start() + 1) as f64;
    let (mut st, mut sy, mut stt, mut sty) = (0.0, 0.0, 0.0, 0.0);
    for l in lags.clone() {
        let t = l as f64 * interval;
        st += t;
        sy += y[l];
        stt += t * t;
        sty += t * y[l];
    }
    let slope = (n * sty - st * sy) / (n * stt - st * st);
    (slope, (sy - slope * st) / n)
}

impl MsdResult {
    /// The largest lag.
    pub fn max_lag(&self) -> usize {
        self.msd.len() - 1
    }

    /// The lag times.
    pub fn times(&self) -> Vec<f64> {
        (0..self.msd.len()).map(|l| l as f64 * self.interval).collect()
    }

    /// `D_s` from the fit over `lags` (`None`: the second half, `max_lag/2..=max_lag`).
    pub fn diffusion(&self, lags: Option<RangeInclusive<usize>>) -> Result<DiffusionFit, SettingError> {
        let max_lag = self.max_lag();
        let lags = lags.unwrap_or(max_lag / 2..=max_lag);
        if *lags.end() > max_lag || lags.end() <= lags.start() {
            return Err(SettingError(format!(
                "msd fit window {}..={}: needs two or more lags within 0..={max_lag}",
                lags.start(),
                lags.end()
            )));
        }
        let two_d = 2.0 * self.dimension as f64;
        let dt = self.interval;
        Ok(DiffusionFit {
            coefficient: self.blocks.functional(|y| line(y, &lags, dt).0 / two_d),
            intercept: self.blocks.functional(|y| line(y, &lags, dt).1),
            lags: (*lags.start(), *lags.end()),
        })
    }

    /// Write the table as CSV: `t, msd, msd_err`, one row per lag.
    pub fn write_csv<W: std::io::Write>(&self, w: W) -> std::io::Result<()> {
        let columns = vec!["t".to_string(), "msd".into(), "msd_err".into()];
        let rows: Vec<Vec<f64>> = self
            .times()
            .into_iter()
            .zip(&self.msd)
            .map(|(t, m)| vec![t, m.mean, m.stderr])
            .collect();
        write_table(w, &columns, &rows)
    }
}
