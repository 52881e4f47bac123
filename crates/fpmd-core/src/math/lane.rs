//! Lanes: the number type of the pair terms, one pair at a time or four.
//!
//! The terms of one pair (`crate::model::pair`) are written once, over a [`Lane`]:
//! `f64` is one pair, [`F64x4`] (x86-64) four pairs side by side in an AVX2 register.
//! Every operation of a lane is the IEEE operation of `f64` in each of its lanes (no
//! fused multiply–add, no reassociation), so a formula evaluated in four lanes gives
//! in each lane the bits it gives in `f64`. Vectors of lanes are [`LaneVect`]; the
//! dimension's cross products over them are [`Dim::lane_cross_vs`] and
//! [`Dim::lane_cross_vv`].
//!
//! [`Dim::lane_cross_vs`]: super::Dim::lane_cross_vs
//! [`Dim::lane_cross_vv`]: super::Dim::lane_cross_vv

use std::ops::{Add, Div, Index, IndexMut, Mul, Neg, Sub};

/// One number per pair: `f64`, or four of them ([`F64x4`]).
pub trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self> + 'static
{
    /// A yes or no per lane.
    type Mask: Copy;
    /// `x` in every lane.
    fn splat(x: f64) -> Self;
    /// The square root, correctly rounded.
    fn sqrt(self) -> Self;
    /// The larger of `self` and `other`, `other` where `self` is NaN.
    fn max(self, other: Self) -> Self;
    /// `self^s` by `f64::powf`, lane by lane.
    fn powf(self, s: f64) -> Self;
    /// `a` where `mask`, else `b`.
    fn select(mask: Self::Mask, a: Self, b: Self) -> Self;
}

impl Lane for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: f64) -> f64 {
        f64::max(self, other)
    }
    #[inline(always)]
    fn powf(self, s: f64) -> f64 {
        f64::powf(self, s)
    }
    #[inline(always)]
    fn select(mask: bool, a: f64, b: f64) -> f64 {
        if mask {
            a
        } else {
            b
        }
    }
}

/// A vector of `N` components, each a lane.
#[derive(Clone, Copy, Debug)]
#[repr(transparent)]
pub struct LaneVect<L, const N: usize>(pub [L; N]);

impl<L: Lane, const N: usize> LaneVect<L, N> {
    /// The zero vector.
    #[inline(always)]
    pub fn zero() -> Self {
        LaneVect([L::splat(0.0); N])
    }

    /// The scalar product, summed as [`super::Vect::dot`] sums it: `((0 + a_0 b_0) +
    /// a_1 b_1) + …`.
    #[inline(always)]
    pub fn dot(self, other: Self) -> L {
        let mut s = L::splat(0.0);
        for k in 0..N {
            s = s + self.0[k] * other.0[k];
        }
        s
    }
}

impl<L: Lane, const N: usize> Add for LaneVect<L, N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] = self.0[k] + rhs.0[k];
        }
        out
    }
}

impl<L: Lane, const N: usize> Sub for LaneVect<L, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] = self.0[k] - rhs.0[k];
        }
        out
    }
}

impl<L: Lane, const N: usize> Neg for LaneVect<L, N> {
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

/// Each component times `s`.
impl<L: Lane, const N: usize> Mul<L> for LaneVect<L, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: L) -> Self {
        let mut out = self;
        for k in 0..N {
            out.0[k] = self.0[k] * s;
        }
        out
    }
}

impl<L, const N: usize> Index<usize> for LaneVect<L, N> {
    type Output = L;
    #[inline(always)]
    fn index(&self, k: usize) -> &L {
        &self.0[k]
    }
}

impl<L, const N: usize> IndexMut<usize> for LaneVect<L, N> {
    #[inline(always)]
    fn index_mut(&mut self, k: usize) -> &mut L {
        &mut self.0[k]
    }
}

/// The operations the pair terms take of a vector of lanes.
pub trait LaneVectorOps<L: Lane>:
    Copy + Add<Output = Self> + Sub<Output = Self> + Neg<Output = Self> + Mul<L, Output = Self> + 'static
{
    /// The zero vector.
    fn zero() -> Self;
    /// The scalar product.
    fn dot(self, other: Self) -> L;
}

impl<L: Lane, const N: usize> LaneVectorOps<L> for LaneVect<L, N> {
    #[inline(always)]
    fn zero() -> Self {
        LaneVect::zero()
    }
    #[inline(always)]
    fn dot(self, other: Self) -> L {
        LaneVect::dot(self, other)
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use avx2::F64x4;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::Lane;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Neg, Sub};

    /// Four `f64` lanes in an AVX2 register.
    ///
    /// Only code compiled for AVX2 (`#[target_feature(enable = "avx2")]`, on a
    /// processor that has it) makes one: its operations, always inlined there, are
    /// single AVX instructions.
    #[derive(Clone, Copy, Debug)]
    #[repr(transparent)]
    pub(crate) struct F64x4(pub(crate) __m256d);

    // SAFETY (every `unsafe` block below): an `F64x4` exists only on a processor with
    // AVX2 (the type's promise), which the intrinsics need.
    macro_rules! binop {
        ($tr:ident, $f:ident, $intrinsic:ident) => {
            impl $tr for F64x4 {
                type Output = Self;
                #[inline(always)]
                fn $f(self, rhs: Self) -> Self {
                    F64x4(unsafe { $intrinsic(self.0, rhs.0) })
                }
            }
        };
    }
    binop!(Add, add, _mm256_add_pd);
    binop!(Sub, sub, _mm256_sub_pd);
    binop!(Mul, mul, _mm256_mul_pd);
    binop!(Div, div, _mm256_div_pd);

    impl Neg for F64x4 {
        type Output = Self;
        /// The sign bit flipped, as `-x` of `f64`.
        #[inline(always)]
        fn neg(self) -> Self {
            F64x4(unsafe { _mm256_xor_pd(self.0, _mm256_set1_pd(-0.0)) })
        }
    }

    #[cold]
    #[inline(never)]
    fn powf4(x: [f64; 4], s: f64) -> [f64; 4] {
        x.map(|x| x.powf(s))
    }

    impl Lane for F64x4 {
        /// All ones or all zeros per lane.
        type Mask = __m256d;
        #[inline(always)]
        fn splat(x: f64) -> Self {
            F64x4(unsafe { _mm256_set1_pd(x) })
        }
        #[inline(always)]
        fn sqrt(self) -> Self {
            F64x4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        /// `vmaxpd` returns its second operand where the first is NaN.
        #[inline(always)]
        fn max(self, other: Self) -> Self {
            F64x4(unsafe { _mm256_max_pd(self.0, other.0) })
        }
        /// Lane by lane, out of line: the pair terms take it for exponents that
        /// the batch does not (`crate::model::weight::power`), so that its call
        /// stays off their path.
        #[inline(always)]
        fn powf(self, s: f64) -> Self {
            let x: [f64; 4] = unsafe { std::mem::transmute(self.0) };
            F64x4(unsafe { std::mem::transmute::<[f64; 4], __m256d>(powf4(x, s)) })
        }
        #[inline(always)]
        fn select(mask: __m256d, a: Self, b: Self) -> Self {
            F64x4(unsafe { _mm256_blendv_pd(b.0, a.0, mask) })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four lanes give each lane's `f64` bits, for every operation, signed zeros and
    /// subnormals included (a NaN as a NaN: Rust leaves its sign and payload open).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn four_lanes_are_four_f64() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        use std::arch::x86_64::*;
        let a = [0.3, -0.0, f64::NAN, 7.5e-310];
        let b = [1.7, 0.0, 2.0, -3.0];
        let canonical = |x: f64| if x.is_nan() { f64::NAN.to_bits() } else { x.to_bits() };
        let bits = |x: F64x4| unsafe { std::mem::transmute::<__m256d, [f64; 4]>(x.0) }.map(canonical);
        let lanes = |x: [f64; 4]| F64x4(unsafe { _mm256_loadu_pd(x.as_ptr()) });
        let (x, y) = (lanes(a), lanes(b));
        let each = |f: fn(f64, f64) -> f64| std::array::from_fn::<_, 4, _>(|k| canonical(f(a[k], b[k])));
        assert_eq!(bits(x + y), each(|a, b| a + b));
        assert_eq!(bits(x - y), each(|a, b| a - b));
        assert_eq!(bits(x * y), each(|a, b| a * b));
        assert_eq!(bits(x / y), each(|a, b| a / b));
        assert_eq!(bits(-x), each(|a, _| -a));
        assert_eq!(bits(x.sqrt()), each(|a, _| a.sqrt()));
        assert_eq!(bits(x.powf(0.37)), each(|a, _| a.powf(0.37)));
        // max: NaN and numbers (which of two equal zeros is left open).
        let (m, want) = (bits(x.max(F64x4::splat(0.0))), each(|a, _| Lane::max(a, 0.0)));
        assert_eq!([m[0], m[2], m[3]], [want[0], want[2], want[3]]);
        let mask = unsafe { _mm256_castsi256_pd(_mm256_setr_epi64x(-1, 0, -1, 0)) };
        let pick = [a[0], b[1], a[2], b[3]].map(f64::to_bits);
        assert_eq!(bits(F64x4::select(mask, x, y)), pick);
    }
}
