//! Time-averaged profiles along one axis of the box.
//!
//! The box length `L` along the chosen axis is cut into `nbins` slabs of volume
//! `V_b = V / nbins`. For each sample, with `i ∈ b` the particles in slab b (positions
//! wrapped into [0, L) along a periodic axis; outside [0, L) along an open axis they
//! are left out):
//!
//! * number density `n_b = N_b / V_b`;
//! * mass-weighted mean velocity `u_b = Σ_{i∈b} m_i v_i / Σ_{i∈b} m_i`, every component;
//! * mean spin `Σ_{i∈b} ω_i / N_b`, every spin component (one, z, in 2D; three in 3D);
//! * kinetic temperature `k_B T_b = Σ_{i∈b} m_i |v_i - u_b|² / (D (N_b - 1))`, with the
//!   velocity relative to the slab's own mean velocity in that same sample, which
//!   removes the slab's D centre-of-mass degrees of freedom (docs/model.md §6 for the
//!   whole box); slabs with fewer than two particles do not contribute;
//! * shear stress `Σ_{i∈b} s_i / V_b`, where `s_i` is the per-particle contribution to
//!   `V Π^{αβ}` (docs/model.md §6) of the chosen component, computed by the caller: the
//!   kinetic part `m_i v_i^α v_i^β` plus half of the virial `r_ij^α F_ij^β` of each pair
//!   the particle belongs to, so that `Σ_i s_i = V Π^{αβ}`.
//!
//! Time averages are ratios of sums over samples (total momentum over total mass,
//! total `Σ m |v - u_b|²` over total degrees of freedom), so that every particle
//! counts with the same weight whichever sample it was in. The standard error of each
//! slab's time average comes from block averaging over samples ([`crate::blocks`]).

use crate::blocks::{BlockSums, DEFAULT_MAX_BLOCKS};
use crate::{write_table, Estimate, SettingError, AXES};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Dim, VectorOps};
use serde::{Deserialize, Serialize};
use std::marker::PhantomData;

/// The masses of the particles.
#[derive(Clone, Copy, Debug)]
pub enum Masses<'a> {
    /// Every particle has this mass.
    Uniform(f64),
    /// Particle i has mass `masses[types[i]]`.
    ByType {
        /// The type of each particle.
        types: &'a [u32],
        /// The mass of each type.
        masses: &'a [f64],
    },
    /// Particle i has mass `masses[i]`.
    PerParticle(&'a [f64]),
}

impl Masses<'_> {
    /// The mass of particle i.
    #[inline]
    pub fn of(&self, i: usize) -> f64 {
        match self {
            Masses::Uniform(m) => *m,
            Masses::ByType { types, masses } => masses[types[i] as usize],
            Masses::PerParticle(m) => m[i],
        }
    }
}

/// What to measure.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileSettings {
    /// The axis along which the box is cut into slabs (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// The number of slabs.
    pub nbins: usize,
    /// Whether the caller supplies per-particle stress contributions.
    pub stress: bool,
}

/// One sample of the particles, in any fixed order.
#[derive(Clone, Copy, Debug)]
pub struct ProfileSample<'a, D: Dim> {
    /// Positions (wrapped or not: they are wrapped here along periodic axes).
    pub positions: &'a [D::Vector],
    /// Velocities.
    pub velocities: &'a [D::Vector],
    /// Spins.
    pub spins: &'a [D::Spin],
    /// Masses.
    pub masses: Masses<'a>,
    /// Per-particle contributions `s_i` to `V Π^{αβ}` of the chosen component
    /// (required when [`ProfileSettings::stress`] is set).
    pub stress: Option<&'a [f64]>,
}

/// The streaming accumulator of profiles.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Profile<D: Dim> {
    settings: ProfileSettings,
    length: f64,
    blocks: BlockSums,
    #[serde(skip)]
    _dim: PhantomData<D>,
}

/// Offsets of the quantities of one slab in the block vector.
struct Layout {
    velocity: usize,
    spin: usize,
    temperature: usize,
    stress: usize,
    width: usize,
}

impl<D: Dim> Profile<D> {
    /// The bytes that a profile of `nbins` slabs (with the stress, if `stress`) will come
    /// to hold, with the sums of one sample, saturating.
    pub fn memory_bytes(nbins: usize, stress: bool) -> u64 {
        let width = nbins.saturating_mul(Self::layout(stress).width);
        BlockSums::memory_bytes(width).saturating_add((width as u64).saturating_mul(8))
    }

    /// A profile with these settings.
    pub fn new(settings: ProfileSettings) -> Result<Self, SettingError> {
        if settings.axis >= D::D {
            return Err(SettingError(format!(
                "profile.axis = {}: must be below the dimension {}",
                settings.axis,
                D::D
            )));
        }
        if settings.nbins == 0 {
            return Err(SettingError("profile.nbins = 0: must be at least 1".into()));
        }
        let width = settings.nbins * Self::layout(settings.stress).width;
        Ok(Profile {
            settings,
            length: 0.0,
            blocks: BlockSums::new(width, 1, DEFAULT_MAX_BLOCKS),
            _dim: PhantomData,
        })
    }

    fn layout(stress: bool) -> Layout {
        let velocity = 1;
        let spin = velocity + D::D;
        let temperature = spin + D::SPIN_DOF;
        let stress_at = temperature + 1;
        Layout {
            velocity,
            spin,
            temperature,
            stress: stress_at,
            width: stress_at + stress as usize,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &ProfileSettings {
        &self.settings
    }

    /// Add one sample.
    pub fn sample(&mut self, sim_box: &SimBox<D>, s: &ProfileSample<'_, D>) {
        let n = s.positions.len();
        assert!(
            s.velocities.len() == n && s.spins.len() == n,
            "profile: arrays of unequal length"
        );
        let stress = if self.settings.stress {
            let st = s
                .stress
                .expect("profile: stress contributions required by the settings");
            assert_eq!(st.len(), n, "profile: one stress contribution per particle");
            Some(st)
        } else {
            None
        };
        let axis = self.settings.axis;
        let nbins = self.settings.nbins;
        let length = sim_box.lengths[axis];
        let periodic = sim_box.periodic[axis];
        let bin_volume = sim_box.volume() / nbins as f64;
        self.length = length;

        let d = D::D;
        let sd = D::SPIN_DOF;
        let mut count = vec![0.0; nbins];
        let mut mass = vec![0.0; nbins];
        let mut momentum = vec![0.0; nbins * d];
        let mut twice_kinetic = vec![0.0; nbins];
        let mut spin = vec![0.0; nbins * sd];
        let mut stress_sum = vec![0.0; nbins];
        for i in 0..n {
            let mut x = s.positions[i][axis];
            if periodic {
                x = x.rem_euclid(length);
            } else if !(0.0..length).contains(&x) {
                continue;
            }
            let b = ((x / length * nbins as f64) as usize).min(nbins - 1);
            let m = s.masses.of(i);
            let v = s.velocities[i];
            count[b] += 1.0;
            mass[b] += m;
            for k in 0..d {
                momentum[b * d + k] += m * v[k];
            }
            twice_kinetic[b] += m * v.dot(v);
            for k in 0..sd {
                spin[b * sd + k] += s.spins[i][k];
            }
            if let Some(st) = stress {
                stress_sum[b] += st[i];
            }
        }

        let lay = Self::layout(self.settings.stress);
        let (sums, weights) = self.blocks.next_unit();
        for b in 0..nbins {
            let o = b * lay.width;
            sums[o] += count[b] / bin_volume;
            weights[o] += 1.0;
            let p = &momentum[b * d..(b + 1) * d];
            for k in 0..d {
                sums[o + lay.velocity + k] += p[k];
                weights[o + lay.velocity + k] += mass[b];
            }
            for k in 0..sd {
                sums[o + lay.spin + k] += spin[b * sd + k];
                weights[o + lay.spin + k] += count[b];
            }
            if count[b] >= 2.0 {
                // Σ m |v - u|² = Σ m v² - |P|² / M.
                let p2: f64 = p.iter().map(|x| x * x).sum();
                sums[o + lay.temperature] += twice_kinetic[b] - p2 / mass[b];
                weights[o + lay.temperature] += d as f64 * (count[b] - 1.0);
            }
            if self.settings.stress {
                sums[o + lay.stress] += stress_sum[b] / bin_volume;
                weights[o + lay.stress] += 1.0;
            }
        }
    }

    /// The number of samples so far.
    pub fn samples(&self) -> u64 {
        self.blocks.units()
    }

    /// The time-averaged profiles with their standard errors.
    pub fn finish(&self) -> ProfileResult {
        let nbins = self.settings.nbins;
        let lay = Self::layout(self.settings.stress);
        let curves = self.blocks.curves();
        let at = |b: usize, k: usize| curves.component(b * lay.width + k);
        let bin_width = self.length / nbins as f64;
        ProfileResult {
            axis: self.settings.axis,
            dimension: D::D,
            bin_width,
            centres: (0..nbins).map(|b| (b as f64 + 0.5) * bin_width).collect(),
            density: (0..nbins).map(|b| at(b, 0)).collect(),
            velocity: (0..D::D)
                .map(|k| (0..nbins).map(|b| at(b, lay.velocity + k)).collect())
                .collect(),
            spin: (0..D::SPIN_DOF)
                .map(|k| (0..nbins).map(|b| at(b, lay.spin + k)).collect())
                .collect(),
            temperature: (0..nbins).map(|b| at(b, lay.temperature)).collect(),
            stress: self
                .settings
                .stress
                .then(|| (0..nbins).map(|b| at(b, lay.stress)).collect()),
            samples: curves.samples,
        }
    }
}

/// Time-averaged profiles; `Estimate::samples` is the number of samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ProfileResult {
    /// The axis.
    pub axis: usize,
    /// The dimension D.
    pub dimension: usize,
    /// The slab width (from the box of the last sample).
    pub bin_width: f64,
    /// The slab centres.
    pub centres: Vec<f64>,
    /// Number density per slab.
    pub density: Vec<Estimate>,
    /// Mean velocity, `velocity[component][slab]`.
    pub velocity: Vec<Vec<Estimate>>,
    /// Mean spin, `spin[component][slab]`: the z component alone in 2D, x, y, z in 3D.
    pub spin: Vec<Vec<Estimate>>,
    /// Kinetic temperature `k_B T` per slab.
    pub temperature: Vec<Estimate>,
    /// Stress `Σ s_i / V_b` per slab, when measured.
    pub stress: Option<Vec<Estimate>>,
    /// The number of samples.
    pub samples: usize,
}

impl ProfileResult {
    /// The CSV column names: the slab centre along the axis, then each quantity and
    /// its error (`density, density_err, v_x, v_x_err, ..., omega_z, omega_z_err,
    /// temperature, temperature_err[, stress, stress_err]`).
    pub fn columns(&self) -> Vec<String> {
        let mut c = vec![AXES[self.axis].to_string()];
        let mut pair = |name: String| {
            c.push(name.clone());
            c.push(format!("{name}_err"));
        };
        pair("density".into());
        for k in 0..self.velocity.len() {
            pair(format!("v_{}", AXES[k]));
        }
        let spin_axes: &[&str] = if self.spin.len() == 1 { &["z"] } else { &AXES };
        for a in spin_axes {
            pair(format!("omega_{a}"));
        }
        pair("temperature".into());
        if self.stress.is_some() {
            pair("stress".into());
        }
        c
    }

    /// Write the profiles as CSV: the header, then one row per slab.
    pub fn write_csv<W: std::io::Write>(&self, w: W) -> std::io::Result<()> {
        let rows: Vec<Vec<f64>> = (0..self.centres.len())
            .map(|b| {
                let mut r = vec![self.centres[b]];
                let mut push = |e: &Estimate| {
                    r.push(e.mean);
                    r.push(e.stderr);
                };
                push(&self.density[b]);
                for v in &self.velocity {
                    push(&v[b]);
                }
                for s in &self.spin {
                    push(&s[b]);
                }
                push(&self.temperature[b]);
                if let Some(st) = &self.stress {
                    push(&st[b]);
                }
                r
            })
            .collect();
        write_table(w, &self.columns(), &rows)
    }
}
