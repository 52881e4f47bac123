//! Time autocorrelation functions of streamed signals, averaged over time origins and
//! over particles (Allen & Tildesley, *Computer Simulation of Liquids*, 2nd ed., §8.1).
//!
//! For a per-particle signal `a_i(t)` (a velocity, a spin, or any vector) sampled every
//! `Δ` in time, with time origins every `k` samples,
//!
//! ```text
//! C(t_l) = ⟨a_i(t0) · a_i(t0 + t_l)⟩_{i, t0},   t_l = l Δ,   l = 0..=max_lag,
//! ```
//!
//! the average running over all particles and all origins `t0` for which `t0 + t_l`
//! was sampled. Derived quantities, with trapezoid integrals over `[0, t_max]`:
//!
//! * the normalised function `c(t) = C(t) / C(0)`;
//! * the running integral `I(t_l) = Δ [C_0/2 + C_1 + ... + C_{l-1} + C_l/2]`;
//! * the decay time `τ_int = ∫ c dt`, and an exponential decay time `τ_fit` from a
//!   weighted least-squares fit of `ln c(t) = -t/τ` through the origin over the lags
//!   from 1 up to where `c` first falls to 0.1, with weights `c²` (the inverse
//!   variance of `ln c` when the noise of `c` is uniform);
//! * for the velocity, the self-diffusion coefficient
//!   `D_s = (1/d) ∫_0^∞ ⟨v_i(0)·v_i(t)⟩ dt` (Green–Kubo; Allen & Tildesley eq. 2.116).
//!
//! Errors: the run is cut into blocks of at least `max_lag + 1` samples, each product
//! `a(t0) · a(t)` belonging to the block of its later time `t`; each block gives its
//! own correlation function, and the error of every derived quantity is the block
//! error of that quantity computed block by block ([`crate::blocks`]).
//!
//! Cost per sample: `N × components × (max_lag / k + 1)` multiply-adds. Memory (and
//! checkpoint size): the stored origins, `8 N × components × (max_lag / k + 1)` bytes
//! (240 MB for N = 10⁵ velocities in 3D with max_lag = 100 and k = 1: choose k ≈ 10
//! there), plus at most 256 blocks of `max_lag + 1` sums and weights.

use crate::blocks::{BlockCurves, BlockSums, DEFAULT_MAX_BLOCKS};
use crate::{write_table, Estimate, SettingError};
use fpmd_core::math::VectorOps;
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;

/// The time grid of a correlation measurement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CorrelationSettings {
    /// The largest lag, in samples.
    pub max_lag: usize,
    /// Samples between two time origins (1: every sample is an origin).
    pub origin_every: usize,
    /// The time between two samples.
    pub interval: f64,
}

impl CorrelationSettings {
    pub(crate) fn check(&self, what: &str) -> Result<(), SettingError> {
        if self.max_lag == 0 {
            return Err(SettingError(format!("{what}.max_lag = 0: must be at least 1")));
        }
        if self.origin_every == 0 {
            return Err(SettingError(format!("{what}.origin_every = 0: must be at least 1")));
        }
        if !(self.interval > 0.0 && self.interval.is_finite()) {
            return Err(SettingError(format!(
                "{what}.interval = {}: must be a positive time",
                self.interval
            )));
        }
        Ok(())
    }
}

/// The stored time origins: a ring of `max_lag / k + 1` snapshots of `width` numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct OriginRing {
    width: usize,
    every: usize,
    max_lag: usize,
    values: Vec<f64>,
    times: Vec<Option<u64>>,
}

impl OriginRing {
    /// The bytes of a ring of `width` numbers per origin, saturating.
    pub(crate) fn memory_bytes(width: usize, max_lag: usize, every: usize) -> u64 {
        let slots = (max_lag / every.max(1)) as u64 + 1;
        slots
            .saturating_mul(width as u64)
            .saturating_mul(8)
            .saturating_add(slots.saturating_mul(16))
    }

    pub(crate) fn new(width: usize, max_lag: usize, every: usize) -> Self {
        let slots = max_lag / every + 1;
        OriginRing {
            width,
            every,
            max_lag,
            values: vec![0.0; slots * width],
            times: vec![None; slots],
        }
    }

    /// Store the sample at time `t` if it is an origin; `fill` writes its `width` numbers.
    pub(crate) fn offer(&mut self, t: u64, fill: impl FnOnce(&mut [f64])) {
        if t.is_multiple_of(self.every as u64) {
            let slot = (t / self.every as u64) as usize % self.times.len();
            self.times[slot] = Some(t);
            fill(&mut self.values[slot * self.width..(slot + 1) * self.width]);
        }
    }

    /// Call `f(lag, origin)` for every stored origin within `max_lag` before `t`.
    pub(crate) fn for_each(&self, t: u64, mut f: impl FnMut(usize, &[f64])) {
        for (slot, t0) in self.times.iter().enumerate() {
            if let Some(t0) = *t0 {
                let lag = (t - t0) as usize;
                if lag <= self.max_lag {
                    f(lag, &self.values[slot * self.width..(slot + 1) * self.width]);
                }
            }
        }
    }
}

/// The streaming autocorrelation of a per-particle signal of vector type `V`
/// (`D::Vector` for velocities, `D::Spin` for spins, `Vect<1>` for scalars).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Autocorrelation<V: VectorOps> {
    settings: CorrelationSettings,
    channels: usize,
    samples: u64,
    origins: OriginRing,
    blocks: BlockSums,
    #[serde(skip)]
    _signal: PhantomData<V>,
}

impl<V: VectorOps> Autocorrelation<V> {
    /// The bytes that [`Autocorrelation::new`] with these arguments will come to hold
    /// (the stored origins and the block sums), saturating: for a memory check before
    /// anything is allocated.
    pub fn memory_bytes(channels: usize, settings: &CorrelationSettings) -> u64 {
        let width = (channels as u64).saturating_mul(V::LEN as u64);
        OriginRing::memory_bytes(
            width.min(usize::MAX as u64) as usize,
            settings.max_lag,
            settings.origin_every,
        )
        .saturating_add(BlockSums::memory_bytes(settings.max_lag.saturating_add(1)))
    }

    /// The autocorrelation of a signal of `channels` particles (or independent
    /// channels, averaged over like particles).
    pub fn new(channels: usize, settings: CorrelationSettings) -> Result<Self, SettingError> {
        settings.check("correlation")?;
        if channels == 0 {
            return Err(SettingError("correlation: no particles (channels = 0)".into()));
        }
        let max_lag = settings.max_lag;
        Ok(Autocorrelation {
            origins: OriginRing::new(channels * V::LEN, max_lag, settings.origin_every),
            blocks: BlockSums::new(max_lag + 1, max_lag as u64 + 1, DEFAULT_MAX_BLOCKS),
            settings,
            channels,
            samples: 0,
            _signal: PhantomData,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &CorrelationSettings {
        &self.settings
    }

    /// The number of samples so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Add the signal at the next sample time, one value per channel in a fixed order.
    pub fn sample(&mut self, values: &[V]) {
        assert_eq!(values.len(), self.channels, "correlation: one value per channel");
        let t = self.samples;
        self.origins.offer(t, |o| {
            for (i, v) in values.iter().enumerate() {
                for k in 0..V::LEN {
                    o[i * V::LEN + k] = v[k];
                }
            }
        });
        let (sums, weights) = self.blocks.next_unit();
        let channels = self.channels as f64;
        self.origins.for_each(t, |lag, o| {
            let mut s = 0.0;
            for (i, v) in values.iter().enumerate() {
                for k in 0..V::LEN {
                    s += o[i * V::LEN + k] * v[k];
                }
            }
            sums[lag] += s;
            weights[lag] += channels;
        });
        self.samples += 1;
    }

    /// The correlation function and what follows from it.
    pub fn finish(&self) -> CorrelationResult {
        CorrelationResult::from_curves(self.blocks.curves(), self.settings.interval, V::LEN)
    }
}

/// The trapezoid running integral `Δ [c_0/2 + c_1 + ... + c_l/2]`, zero at l = 0.
pub fn running_integral(c: &[f64], interval: f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(c.len());
    let mut acc = 0.0;
    for l in 0..c.len() {
        if l > 0 {
            acc += 0.5 * interval * (c[l - 1] + c[l]);
        }
        out.push(acc);
    }
    out
}

/// The exponential decay time of a normalised correlation function `c` (c_0 = 1),
/// fitted on the lags `1..=last` with weights `w` (see the module docs).
fn fitted_decay(c: &[f64], w: &[f64], last: usize, interval: f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for l in 1..=last {
        if c[l] <= 0.0 {
            return f64::NAN;
        }
        let t = l as f64 * interval;
        num -= w[l] * t * c[l].ln();
        den += w[l] * t * t;
    }
    den / num
}

/// A correlation function with its errors, from [`Autocorrelation::finish`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CorrelationResult {
    /// The time between samples Δ.
    pub interval: f64,
    /// The number of components of the signal (d for a velocity).
    pub components: usize,
    /// `C(t_l)`, l = 0..=max_lag.
    pub function: Vec<Estimate>,
    /// `C(t_l) / C(0)`.
    pub normalized: Vec<Estimate>,
    /// The trapezoid running integral of `C` from 0 to `t_l`.
    pub running_integral: Vec<Estimate>,
    /// The integral of `C` up to the largest lag.
    pub integral: Estimate,
    /// The integral of `C / C(0)` up to the largest lag.
    pub decay_time: Estimate,
    /// The exponential decay time fitted to `C / C(0)` (NaN if it falls below 0.1 at
    /// the first lag).
    pub fitted_decay_time: Estimate,
    /// The run and per-block correlation functions, for other functionals.
    pub blocks: BlockCurves,
}

impl CorrelationResult {
    pub(crate) fn from_curves(curves: BlockCurves, interval: f64, components: usize) -> Self {
        let normalize = |c: &[f64]| c.iter().map(|x| x / c[0]).collect::<Vec<f64>>();
        let norm = curves.map(normalize);
        let running = curves.map(|c| running_integral(c, interval));
        let last_lag = curves.mean.len() - 1;
        let integral = running.component(last_lag);
        let decay_time = curves.functional(|c| running_integral(&normalize(c), interval)[last_lag]);
        let mean_norm = &norm.mean;
        let last = mean_norm.iter().skip(1).take_while(|&&x| x > 0.1).count();
        let weights: Vec<f64> = mean_norm.iter().map(|x| x * x).collect();
        let fitted_decay_time = if last == 0 {
            Estimate {
                mean: f64::NAN,
                stderr: f64::NAN,
                samples: curves.samples,
            }
        } else {
            curves.functional(|c| fitted_decay(&normalize(c), &weights, last, interval))
        };
        CorrelationResult {
            interval,
            components,
            function: curves.components(),
            normalized: norm.components(),
            running_integral: running.components(),
            integral,
            decay_time,
            fitted_decay_time,
            blocks: curves,
        }
    }

    /// The lag times `t_l = l Δ`.
    pub fn times(&self) -> Vec<f64> {
        (0..self.function.len()).map(|l| l as f64 * self.interval).collect()
    }

    /// The slope of `ln(C(t)/C(0))` against t, fitted by an unweighted straight line
    /// over `lags`, with its error from the blocks (NaN where C ≤ 0 there): `−1/τ` for an
    /// exponential decay, fitted past its start, unlike [`Self::fitted_decay_time`].
    pub fn log_slope(&self, lags: std::ops::RangeInclusive<usize>) -> Estimate {
        self.blocks.functional(|c| {
            let ln: Vec<f64> = c.iter().map(|&x| (x / c[0]).ln()).collect();
            crate::msd::line(&ln, &lags, self.interval).0
        })
    }

    /// The self-diffusion coefficient `D_s = (1/d) ∫ ⟨v(0)·v(t)⟩ dt`, when the signal is
    /// the velocity (d = its number of components).
    pub fn self_diffusion(&self) -> Estimate {
        scale(self.integral, 1.0 / self.components as f64)
    }

    /// Write the table as CSV: `t, C, C_err, normalized, normalized_err, integral,
    /// integral_err`, one row per lag.
    pub fn write_csv<W: std::io::Write>(&self, w: W) -> std::io::Result<()> {
        let columns: Vec<String> = [
            "t",
            "C",
            "C_err",
            "normalized",
            "normalized_err",
            "integral",
            "integral_err",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let t = self.times();
        let rows: Vec<Vec<f64>> = (0..t.len())
            .map(|l| {
                vec![
                    t[l],
                    self.function[l].mean,
                    self.function[l].stderr,
                    self.normalized[l].mean,
                    self.normalized[l].stderr,
                    self.running_integral[l].mean,
                    self.running_integral[l].stderr,
                ]
            })
            .collect();
        write_table(w, &columns, &rows)
    }
}

/// `f × e` with its error.
pub(crate) fn scale(e: Estimate, f: f64) -> Estimate {
    Estimate {
        mean: e.mean * f,
        stderr: e.stderr * f.abs(),
        samples: e.samples,
    }
}
