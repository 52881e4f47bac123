//! Observables (docs/model.md §3, §6).
//!
//! * Translational temperature `Σ m |v - V_cm|² / (D (N - 1))` (the centre-of-mass
//!   motion removed with its D degrees of freedom) and rotational temperature
//!   `Σ I ω² / (D_rot N_spin)` over particles with spin (D_rot = 1 in 2D, 3 in 3D).
//! * The pressure tensor `Π^{αβ} = (1/V) [Σ_i m v^α v^β + Σ_pairs r_ij^α F_ij^β]`,
//!   split into kinetic, conservative, dissipative and random parts. It is not
//!   symmetric: its antisymmetric part is minus the torque density on the spins.
//!   The pair part is that of the last force evaluation.
//! * Total momentum `Σ m v` and angular momentum `Σ (r × m v + I ω)`, with r the
//!   unwrapped position (r + image · L); with rigid bodies, theirs added
//!   (`M V`, `R × M V + L`).
//! * Under Lees–Edwards shear the temperature and the kinetic part of the pressure
//!   use the peculiar velocity `v - γ̇ (y - L_y/2) x̂` (the imposed streaming removed),
//!   and the rotational temperature the spin relative to the mean spin
//!   (`Σ I ω² - |Σ I ω|²/Σ I` over `D_rot (N_spin - 1)` degrees of freedom), since
//!   the fluid spins at half the vorticity. Momenta stay those of the lab frame.
//!
//! Sums run over fixed chunks and then over chunks in order, so the values do not
//! depend on the number of threads.

use crate::math::{Dim, D3};
use crate::simulation::Simulation;
use crate::threads::CHUNK;
use crate::virial::{Tensor, Virial};
use rayon::prelude::*;

/// The observables at one step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thermo {
    /// The step.
    pub step: u64,
    /// The time.
    pub time: f64,
    /// Translational temperature (k_B T units).
    pub temperature: f64,
    /// Rotational temperature; NaN when no particle has spin.
    pub spin_temperature: f64,
    /// The scalar pressure `tr Π / D`.
    pub pressure: f64,
    /// The full pressure tensor (first D×D entries).
    pub pressure_tensor: Tensor,
    /// `tr Π_kin / D`.
    pub pressure_kinetic: f64,
    /// `tr Π_C / D`.
    pub pressure_conservative: f64,
    /// `tr Π_D / D`.
    pub pressure_dissipative: f64,
    /// `tr Π_R / D`.
    pub pressure_random: f64,
    /// The kinetic tensor part `Σ m v v / V`.
    pub kinetic_tensor: Tensor,
    /// The conservative part.
    pub conservative_tensor: Tensor,
    /// The dissipative part.
    pub dissipative_tensor: Tensor,
    /// The random part.
    pub random_tensor: Tensor,
    /// Total momentum (z = 0 in 2D).
    pub momentum: [f64; 3],
    /// Total angular momentum, orbital + spin (only z in 2D).
    pub angular_momentum: [f64; 3],
    /// Potential energy per particle.
    pub potential_energy: f64,
    /// Kinetic energy (translational + rotational) per particle.
    pub kinetic_energy: f64,
    /// What the walls report (each wall's force on the fluid, particles inside), when
    /// there are walls.
    pub walls: Option<crate::walls::WallReport>,
    /// What the rigid bodies report (each one's state, force and torque), when there
    /// are bodies.
    pub bodies: Option<crate::bodies::BodyReport>,
}

#[derive(Clone, Copy, Default)]
struct Sums {
    mass: f64,
    momentum: [f64; 3],
    mvv: Tensor,
    /// Peculiar momentum (= momentum without shear).
    peculiar: [f64; 3],
    spin_inertia: f64,
    /// `Σ m v²` in the lab frame.
    lab_mvv_trace: f64,
    spin_energy2: f64,
    nspin: usize,
    orbital: [f64; 3],
    spin_momentum: [f64; 3],
}

impl<D: Dim> Simulation<D> {
    /// The observables now. The pair parts of the pressure need the virial of the
    /// last force evaluation (`step(true)`); without it they are reported as zero.
    pub fn thermo(&self) -> Thermo {
        self.assert_settled("Simulation::thermo");
        let p = &self.particles;
        let n = p.len();
        let d = D::D;
        let inv_m = self.inverse_masses();
        let inv_i = self.inverse_inertias();
        let lengths = D::vector_xyz(self.sim_box.lengths);
        let sheared = self.sim_box.is_sheared();
        let parts: Vec<Sums> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut s = Sums::default();
                for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                    let t = p.types[i] as usize;
                    let m = 1.0 / inv_m[t];
                    let v = D::vector_xyz(p.velocities[i]);
                    let x = D::vector_xyz(p.positions[i]);
                    let mut vp = v;
                    if sheared {
                        vp[0] -= self.sim_box.streaming_velocity(x[1]);
                    }
                    let mut xu = [0.0; 3];
                    for k in 0..3 {
                        xu[k] = x[k] + p.images[i][k] as f64 * lengths[k];
                    }
                    s.mass += m;
                    for a in 0..3 {
                        s.momentum[a] += m * v[a];
                        s.peculiar[a] += m * vp[a];
                        s.lab_mvv_trace += m * v[a] * v[a];
                        for b in 0..3 {
                            s.mvv[a][b] += m * vp[a] * vp[b];
                        }
                    }
                    let l = D3::cross_vv(crate::math::Vect(xu), crate::math::Vect(v)).0;
                    for a in 0..3 {
                        s.orbital[a] += m * l[a];
                    }
                    if inv_i[t] != 0.0 {
                        let inertia = 1.0 / inv_i[t];
                        let w = D::spin_xyz(p.spins[i]);
                        s.nspin += 1;
                        s.spin_inertia += inertia;
                        for a in 0..3 {
                            s.spin_energy2 += inertia * w[a] * w[a];
                            s.spin_momentum[a] += inertia * w[a];
                        }
                    }
                }
                s
            })
            .collect();
        let mut s = Sums::default();
        for q in &parts {
            s.mass += q.mass;
            s.spin_energy2 += q.spin_energy2;
            s.spin_inertia += q.spin_inertia;
            s.lab_mvv_trace += q.lab_mvv_trace;
            s.nspin += q.nspin;
            for a in 0..3 {
                s.momentum[a] += q.momentum[a];
                s.peculiar[a] += q.peculiar[a];
                s.orbital[a] += q.orbital[a];
                s.spin_momentum[a] += q.spin_momentum[a];
                for b in 0..3 {
                    s.mvv[a][b] += q.mvv[a][b];
                }
            }
        }
        let volume = self.sim_box.volume();
        // Kinetic energy relative to the centre of mass: Σ m v v - P P / M.
        let mut kin = [[0.0; 3]; 3];
        let mut trace_rel = 0.0;
        for a in 0..d {
            for b in 0..d {
                kin[a][b] = s.mvv[a][b] / volume;
            }
            trace_rel += s.mvv[a][a] - s.peculiar[a] * s.peculiar[a] / s.mass;
        }
        let dof = (d * n.saturating_sub(1)).max(1) as f64;
        let temperature = trace_rel / dof;
        let spin_temperature = if s.nspin == 0 {
            f64::NAN
        } else if sheared {
            let l2: f64 = s.spin_momentum.iter().map(|x| x * x).sum();
            (s.spin_energy2 - l2 / s.spin_inertia) / (D::SPIN_DOF * s.nspin.saturating_sub(1)).max(1) as f64
        } else {
            s.spin_energy2 / (D::SPIN_DOF * s.nspin) as f64
        };
        let vir = self.virial().copied().unwrap_or_default();
        let scale = |t: &Tensor| -> Tensor {
            let mut o = [[0.0; 3]; 3];
            for a in 0..d {
                for b in 0..d {
                    o[a][b] = t[a][b] / volume;
                }
            }
            o
        };
        let (pc, pd, pr) = (scale(&vir.conservative), scale(&vir.dissipative), scale(&vir.random));
        let mut total = [[0.0; 3]; 3];
        for a in 0..d {
            for b in 0..d {
                total[a][b] = kin[a][b] + pc[a][b] + pd[a][b] + pr[a][b];
            }
        }
        let tr = |t: &Tensor| (0..d).map(|a| t[a][a]).sum::<f64>() / d as f64;
        let mut angular = [0.0; 3];
        for a in 0..3 {
            angular[a] = s.orbital[a] + s.spin_momentum[a];
        }
        // The momentum of fluid and bodies together, which the pairs and bounces
        // between them conserve.
        let mut momentum = s.momentum;
        if let Some(b) = self.bodies() {
            let (pb, lb) = b.momentum();
            for a in 0..3 {
                momentum[a] += pb[a];
                angular[a] += lb[a];
            }
        }
        if d == 2 {
            angular[0] = 0.0;
            angular[1] = 0.0;
        }
        let Virial { potential_energy, .. } = vir;
        let nn = n.max(1) as f64;
        Thermo {
            step: self.step,
            time: self.time(),
            temperature,
            spin_temperature,
            pressure: tr(&total),
            pressure_tensor: total,
            pressure_kinetic: tr(&kin),
            pressure_conservative: tr(&pc),
            pressure_dissipative: tr(&pd),
            pressure_random: tr(&pr),
            kinetic_tensor: kin,
            conservative_tensor: pc,
            dissipative_tensor: pd,
            random_tensor: pr,
            momentum,
            angular_momentum: angular,
            potential_energy: potential_energy / nn,
            kinetic_energy: 0.5 * (s.lab_mvv_trace + s.spin_energy2) / nn,
            walls: self.walls().map(|w| w.report(&p.positions)),
            bodies: self.bodies().map(|b| b.report(&p.positions)),
        }
    }
}
