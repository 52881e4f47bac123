//! Small fixed-size vectors and the spatial dimension as a type.
//!
//! One code path serves D = 2 and D = 3 (docs/model.md §1): the dimension is a type
//! parameter implementing [`Dim`], which fixes the vector type ([`Vect<2>`] or
//! [`Vect<3>`]) and the spin type. In 3D the spin is a 3-vector; in 2D it is the
//! scalar z component, stored as a [`Vect<1>`] so that every vector operation applies
//! to it unchanged. The two cross products of docs/model.md §1 are the only places where
//! the dimensions differ:
//!
//! * `a × ω` of a vector and a spin: in 2D `(a_y ω, -a_x ω)`;
//! * `a × b` of two vectors, a spin: in 2D the scalar `a_x b_y - a_y b_x`.
//!
//! Both are written once, over lanes ([`lane`]): one pair's vectors or four pairs'.

pub mod lane;

use lane::{Lane, LaneVect, LaneVectorOps};
use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Index, IndexMut, Mul, Neg, Sub, SubAssign};

/// A vector of `N` components of `f64`.
#[derive(Clone, Copy, PartialEq, Debug)]
#[repr(transparent)]
pub struct Vect<const N: usize>(pub [f64; N]);

impl<const N: usize> Default for Vect<N> {
    fn default() -> Self {
        Vect([0.0; N])
    }
}

impl<const N: usize> Vect<N> {
    /// The zero vector.
    pub const ZERO: Self = Vect([0.0; N]);

    /// The scalar product `self · other`.
    #[inline(always)]
    pub fn dot(self, other: Self) -> f64 {
        let mut s = 0.0;
        for k in 0..N {
            s += self.0[k] * other.0[k];
        }
        s
    }

    /// The squared Euclidean norm.
    #[inline(always)]
    pub fn norm2(self) -> f64 {
        self.dot(self)
    }

    /// The Euclidean norm.
    #[inline(always)]
    pub fn norm(self) -> f64 {
        self.norm2().sqrt()
    }

    /// A vector with every component equal to `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Vect([x; N])
    }

    /// The components as a slice.
    pub fn as_slice(&self) -> &[f64] {
        &self.0
    }

    /// Whether every component is finite.
    pub fn is_finite(self) -> bool {
        self.0.iter().all(|x| x.is_finite())
    }

    /// Component-wise product.
    #[inline(always)]
    pub fn hadamard(self, other: Self) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] *= other.0[k];
        }
        out
    }
}

macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Vect<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                let mut out = self;
                for k in 0..N {
                    out.0[k] = self.0[k] $op rhs.0[k];
                }
                out
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);

impl<const N: usize> AddAssign for Vect<N> {
    #[inline(always)]
    fn add_assign(&mut self, rhs: Self) {
        for k in 0..N {
            self.0[k] += rhs.0[k];
        }
    }
}
impl<const N: usize> SubAssign for Vect<N> {
    #[inline(always)]
    fn sub_assign(&mut self, rhs: Self) {
        for k in 0..N {
            self.0[k] -= rhs.0[k];
        }
    }
}
impl<const N: usize> Mul<f64> for Vect<N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: f64) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] *= s;
        }
        out
    }
}
impl<const N: usize> Mul<Vect<N>> for f64 {
    type Output = Vect<N>;
    #[inline(always)]
    fn mul(self, v: Vect<N>) -> Vect<N> {
        v * self
    }
}
impl<const N: usize> Div<f64> for Vect<N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, s: f64) -> Self {
        self * (1.0 / s)
    }
}
impl<const N: usize> Neg for Vect<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] = -self.0[k];
        }
        out
    }
}
impl<const N: usize> Index<usize> for Vect<N> {
    type Output = f64;
    #[inline(always)]
    fn index(&self, k: usize) -> &f64 {
        &self.0[k]
    }
}
impl<const N: usize> IndexMut<usize> for Vect<N> {
    #[inline(always)]
    fn index_mut(&mut self, k: usize) -> &mut f64 {
        &mut self.0[k]
    }
}

/// Operations every vector-like type of the engine provides (positions, velocities
/// and spins alike).
pub trait VectorOps:
    Copy
    + Send
    + Sync
    + Debug
    + PartialEq
    + Default
    + Add<Output = Self>
    + Sub<Output = Self>
    + AddAssign
    + SubAssign
    + Mul<f64, Output = Self>
    + Neg<Output = Self>
    + Index<usize, Output = f64>
    + IndexMut<usize>
    + 'static
{
    /// Number of components.
    const LEN: usize;
    /// The zero vector.
    fn zero() -> Self;
    /// The scalar product.
    fn dot(self, other: Self) -> f64;
    /// Whether every component is finite.
    fn is_finite(self) -> bool;
    /// Component-wise product.
    fn hadamard(self, other: Self) -> Self;
}

impl<const N: usize> VectorOps for Vect<N> {
    const LEN: usize = N;
    #[inline(always)]
    fn zero() -> Self {
        Self::ZERO
    }
    #[inline(always)]
    fn dot(self, other: Self) -> f64 {
        Vect::dot(self, other)
    }
    fn is_finite(self) -> bool {
        Vect::is_finite(self)
    }
    #[inline(always)]
    fn hadamard(self, other: Self) -> Self {
        Vect::hadamard(self, other)
    }
}

/// The spatial dimension: D = 2 ([`D2`]) or D = 3 ([`D3`]).
pub trait Dim: Copy + Send + Sync + Debug + Default + 'static {
    /// The dimension D.
    const D: usize;
    /// Number of components of the spin (1 in 2D, 3 in 3D).
    const SPIN_DOF: usize;
    /// Position, velocity and force vectors.
    type Vector: VectorOps;
    /// Angular velocity and torque.
    type Spin: VectorOps;
    /// A vector whose components are lanes ([`lane`]): `LaneVect<L, D>`.
    type LaneVector<L: Lane>: LaneVectorOps<L> + Index<usize, Output = L> + IndexMut<usize>;
    /// A spin whose components are lanes.
    type LaneSpin<L: Lane>: LaneVectorOps<L> + Index<usize, Output = L> + IndexMut<usize>;
    /// `a × ω` for a vector `a` and a spin `ω` (a vector).
    #[inline(always)]
    fn cross_vs(a: Self::Vector, w: Self::Spin) -> Self::Vector {
        Self::from_lanes(Self::lane_cross_vs::<f64>(Self::lanes(a), Self::spin_lanes(w)))
    }
    /// `a × b` for two vectors (a spin).
    #[inline(always)]
    fn cross_vv(a: Self::Vector, b: Self::Vector) -> Self::Spin {
        Self::spin_from_lanes(Self::lane_cross_vv::<f64>(Self::lanes(a), Self::lanes(b)))
    }
    /// [`Dim::cross_vs`] over lanes.
    fn lane_cross_vs<L: Lane>(a: Self::LaneVector<L>, w: Self::LaneSpin<L>) -> Self::LaneVector<L>;
    /// [`Dim::cross_vv`] over lanes.
    fn lane_cross_vv<L: Lane>(a: Self::LaneVector<L>, b: Self::LaneVector<L>) -> Self::LaneSpin<L>;
    /// A vector as one lane per component (the same numbers).
    fn lanes(a: Self::Vector) -> Self::LaneVector<f64>;
    /// [`Dim::lanes`] undone.
    fn from_lanes(a: Self::LaneVector<f64>) -> Self::Vector;
    /// A spin as one lane per component.
    fn spin_lanes(w: Self::Spin) -> Self::LaneSpin<f64>;
    /// [`Dim::spin_lanes`] undone.
    fn spin_from_lanes(w: Self::LaneSpin<f64>) -> Self::Spin;
    /// The spin as three components (x, y, z), for output.
    fn spin_xyz(w: Self::Spin) -> [f64; 3];
    /// The vector as three components, z = 0 in 2D, for output.
    fn vector_xyz(a: Self::Vector) -> [f64; 3];
    /// A vector from the first D of three components.
    fn vector_from_xyz(a: [f64; 3]) -> Self::Vector;
    /// A spin from three components (2D takes z).
    fn spin_from_xyz(w: [f64; 3]) -> Self::Spin;
    /// The components of a run of vectors, one vector after another.
    fn flat(v: &[Self::Vector]) -> &[f64];
    /// The components of a run of spins, one spin after another.
    fn flat_spins(v: &[Self::Spin]) -> &[f64];
    /// [`Dim::flat`], to write.
    fn flat_mut(v: &mut [Self::Vector]) -> &mut [f64];
    /// [`Dim::flat_spins`], to write.
    fn flat_spins_mut(v: &mut [Self::Spin]) -> &mut [f64];
}

/// Two dimensions: the spin is the scalar z component.
#[derive(Clone, Copy, Debug, Default)]
pub struct D2;

/// Three dimensions: the spin is a 3-vector.
#[derive(Clone, Copy, Debug, Default)]
pub struct D3;

impl Dim for D2 {
    const D: usize = 2;
    const SPIN_DOF: usize = 1;
    type Vector = Vect<2>;
    type Spin = Vect<1>;
    type LaneVector<L: Lane> = LaneVect<L, 2>;
    type LaneSpin<L: Lane> = LaneVect<L, 1>;
    #[inline(always)]
    fn lane_cross_vs<L: Lane>(a: LaneVect<L, 2>, w: LaneVect<L, 1>) -> LaneVect<L, 2> {
        LaneVect([a.0[1] * w.0[0], -a.0[0] * w.0[0]])
    }
    #[inline(always)]
    fn lane_cross_vv<L: Lane>(a: LaneVect<L, 2>, b: LaneVect<L, 2>) -> LaneVect<L, 1> {
        LaneVect([a.0[0] * b.0[1] - a.0[1] * b.0[0]])
    }
    #[inline(always)]
    fn lanes(a: Vect<2>) -> LaneVect<f64, 2> {
        LaneVect(a.0)
    }
    #[inline(always)]
    fn from_lanes(a: LaneVect<f64, 2>) -> Vect<2> {
        Vect(a.0)
    }
    #[inline(always)]
    fn spin_lanes(w: Vect<1>) -> LaneVect<f64, 1> {
        LaneVect(w.0)
    }
    #[inline(always)]
    fn spin_from_lanes(w: LaneVect<f64, 1>) -> Vect<1> {
        Vect(w.0)
    }
    fn spin_xyz(w: Vect<1>) -> [f64; 3] {
        [0.0, 0.0, w.0[0]]
    }
    fn vector_xyz(a: Vect<2>) -> [f64; 3] {
        [a.0[0], a.0[1], 0.0]
    }
    fn flat(v: &[Vect<2>]) -> &[f64] {
        // SAFETY: `Vect<N>` is a transparent `[f64; N]`, so n of them are n·N f64s.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f64>(), 2 * v.len()) }
    }
    fn flat_spins(v: &[Vect<1>]) -> &[f64] {
        // SAFETY: as for `flat`.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f64>(), v.len()) }
    }
    fn flat_mut(v: &mut [Vect<2>]) -> &mut [f64] {
        // SAFETY: as for `flat`.
        unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<f64>(), 2 * v.len()) }
    }
    fn flat_spins_mut(v: &mut [Vect<1>]) -> &mut [f64] {
        // SAFETY: as for `flat`.
        unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<f64>(), v.len()) }
    }
    fn vector_from_xyz(a: [f64; 3]) -> Vect<2> {
        Vect([a[0], a[1]])
    }
    fn spin_from_xyz(w: [f64; 3]) -> Vect<1> {
        Vect([w[2]])
    }
}

impl Dim for D3 {
    const D: usize = 3;
    const SPIN_DOF: usize = 3;
    type Vector = Vect<3>;
    type Spin = Vect<3>;
    type LaneVector<L: Lane> = LaneVect<L, 3>;
    type LaneSpin<L: Lane> = LaneVect<L, 3>;
    #[inline(always)]
    fn lane_cross_vs<L: Lane>(a: LaneVect<L, 3>, w: LaneVect<L, 3>) -> LaneVect<L, 3> {
        Self::lane_cross_vv(a, w)
    }
    #[inline(always)]
    fn lane_cross_vv<L: Lane>(a: LaneVect<L, 3>, b: LaneVect<L, 3>) -> LaneVect<L, 3> {
        LaneVect([
            a.0[1] * b.0[2] - a.0[2] * b.0[1],
            a.0[2] * b.0[0] - a.0[0] * b.0[2],
            a.0[0] * b.0[1] - a.0[1] * b.0[0],
        ])
    }
    #[inline(always)]
    fn lanes(a: Vect<3>) -> LaneVect<f64, 3> {
        LaneVect(a.0)
    }
    #[inline(always)]
    fn from_lanes(a: LaneVect<f64, 3>) -> Vect<3> {
        Vect(a.0)
    }
    #[inline(always)]
    fn spin_lanes(w: Vect<3>) -> LaneVect<f64, 3> {
        LaneVect(w.0)
    }
    #[inline(always)]
    fn spin_from_lanes(w: LaneVect<f64, 3>) -> Vect<3> {
        Vect(w.0)
    }
    fn spin_xyz(w: Vect<3>) -> [f64; 3] {
        w.0
    }
    fn vector_xyz(a: Vect<3>) -> [f64; 3] {
        a.0
    }
    fn flat(v: &[Vect<3>]) -> &[f64] {
        // SAFETY: `Vect<N>` is a transparent `[f64; N]`, so n of them are n·N f64s.
        unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f64>(), 3 * v.len()) }
    }
    fn flat_spins(v: &[Vect<3>]) -> &[f64] {
        Self::flat(v)
    }
    fn flat_mut(v: &mut [Vect<3>]) -> &mut [f64] {
        // SAFETY: as for `flat`.
        unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<f64>(), 3 * v.len()) }
    }
    fn flat_spins_mut(v: &mut [Vect<3>]) -> &mut [f64] {
        Self::flat_mut(v)
    }
    fn vector_from_xyz(a: [f64; 3]) -> Vect<3> {
        Vect(a)
    }
    fn spin_from_xyz(w: [f64; 3]) -> Vect<3> {
        Vect(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_products_2d_match_the_z_component_of_3d() {
        let a = Vect([0.3, -1.2]);
        let b = Vect([2.0, 0.7]);
        let w = Vect([1.5]);
        let a3 = Vect([0.3, -1.2, 0.0]);
        let b3 = Vect([2.0, 0.7, 0.0]);
        let w3 = Vect([0.0, 0.0, 1.5]);
        assert_eq!(D2::cross_vv(a, b).0[0], D3::cross_vv(a3, b3).0[2]);
        let c = D2::cross_vs(a, w);
        let c3 = D3::cross_vs(a3, w3);
        assert_eq!([c.0[0], c.0[1], 0.0], c3.0);
    }

    #[test]
    fn negation_is_exact() {
        let a = Vect([0.1, 0.2, 0.3]);
        let b = Vect([0.7, -0.25, 1e-3]);
        assert_eq!(a - b, -(b - a));
    }
}
