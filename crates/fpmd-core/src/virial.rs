//! The pair virial: the tensor `Σ_pairs r_ij ⊗ F_ij` that the pair part of the
//! pressure tensor is made of (docs/model.md §6), split by force. `t[a][b]` holds
//! `Σ r^a F^b`: the first index is that of the separation, the second that of the
//! force.

use crate::math::Dim;

/// A 3×3 tensor (the first D×D entries are used).
pub type Tensor = [[f64; 3]; 3];

/// The pair virial `Σ_pairs r_ij ⊗ F_ij`, split by force, and the potential energy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Virial {
    /// Conservative part.
    pub conservative: Tensor,
    /// Dissipative (friction) part.
    pub dissipative: Tensor,
    /// Random part.
    pub random: Tensor,
    /// `Σ_pairs V(r_ij)`.
    pub potential_energy: f64,
}

/// `t += w r ⊗ f` (the first D×D entries).
#[inline(always)]
pub(crate) fn outer_add<D: Dim>(t: &mut Tensor, r: D::Vector, f: D::Vector, w: f64) {
    for a in 0..D::D {
        for b in 0..D::D {
            t[a][b] += w * r[a] * f[b];
        }
    }
}
