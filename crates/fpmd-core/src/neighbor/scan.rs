//! The distance test of one particle against a run of candidates: the innermost loop
//! of the pair search, which finds the few j of a run of partner cells that lie within
//! the largest cutoff (about one candidate in six at the benchmark's density).
//!
//! Two forms with the same result to the bit. The scalar loop tests one candidate at
//! a time. On x86-64 processors with AVX2 and FMA (detected at run time, [`Isa::detect`]), the
//! 3D form tests four at a time: it loads the four positions as they are stored (x, y,
//! z one after another) and transposes their squared separations into columns. Both
//! compute `r = x_s - x_j` and `|r|² = (r_x² + r_y²) + r_z²`, the same operations in
//! the same order, with no fused multiply–add, so they keep the same pairs and hand on
//! the same separations, in ascending j.
//!
//! The force loop without the virial takes a third form ([`lanes_avx2`]): up to four
//! particles i of one cell side by side, tested together against each candidate j,
//! since a cell holds about three particles while a particle meets its candidates in
//! several short runs. It keeps the same pairs by the same test; the force loop
//! (`crate::forces`) says why its sums stay the same.

use crate::math::{Dim, VectorOps};

/// Which form of the scan a loop uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Isa {
    /// One candidate at a time: every processor.
    Scalar,
    /// Four candidates at a time (3D), on x86-64 with AVX2 and FMA (the pair
    /// batch's first pass, `crate::forces::batch`, fuses its squares; nothing that is
    /// computed does).
    #[cfg(target_arch = "x86_64")]
    Avx2,
}

impl Isa {
    /// The fastest form this processor runs.
    pub(crate) fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return Isa::Avx2;
        }
        Isa::Scalar
    }

    /// Every form this processor runs (for the tests that compare them).
    #[cfg(test)]
    pub(crate) fn available() -> Vec<Isa> {
        let mut out = vec![Isa::Scalar];
        if Isa::detect() != Isa::Scalar {
            out.push(Isa::detect());
        }
        out
    }
}

/// The pair-search test: a candidate at squared distance `r2` is kept unless it lies
/// at or beyond the cutoff or on top of the particle (a NaN is kept, so that it shows).
#[inline(always)]
pub(crate) fn within(r2: f64, cutoff2: f64) -> bool {
    !(r2 >= cutoff2 || r2 == 0.0)
}

/// [`within`] for four squared distances at once, as a lane mask.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn within_mask(r2: std::arch::x86_64::__m256d, cutoff2: std::arch::x86_64::__m256d) -> u32 {
    use std::arch::x86_64::*;
    let keep = _mm256_and_pd(
        _mm256_cmp_pd::<_CMP_NGE_UQ>(r2, cutoff2),
        _mm256_cmp_pd::<_CMP_NEQ_UQ>(r2, _mm256_setzero_pd()),
    );
    _mm256_movemask_pd(keep) as u32
}

/// At most this many candidates are kept by one call of [`select`].
pub(crate) const KEPT: usize = 32;

/// Write to `kept` the j of `from..end` with `0 < |x_s - x_j|² < cutoff2`, in
/// ascending order, and return how many there are and where the scan stopped: `end`,
/// or earlier when `kept` could have overflowed (then call again from there). The
/// scalar form.
#[inline(always)]
pub(crate) fn select_scalar<D: Dim>(
    positions: &[D::Vector],
    xs: D::Vector,
    (from, end): (usize, usize),
    cutoff2: f64,
    kept: &mut [u32; KEPT],
) -> (usize, usize) {
    let mut n = 0;
    let mut j = from;
    while j < end && n < KEPT {
        let r = xs - positions[j];
        let r2 = r.dot(r);
        kept[n] = j as u32;
        n += usize::from(within(r2, cutoff2));
        j += 1;
    }
    (n, j)
}

/// [`select_scalar`], four candidates at a time in 3D (other dimensions: the scalar
/// form).
///
/// # Safety
/// The processor must have AVX2 ([`Isa::detect`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn select_avx2<D: Dim>(
    positions: &[D::Vector],
    xs: D::Vector,
    (from, end): (usize, usize),
    cutoff2: f64,
    kept: &mut [u32; KEPT],
) -> (usize, usize) {
    use std::arch::x86_64::*;
    if D::D != 3 {
        return select_scalar::<D>(positions, xs, (from, end), cutoff2, kept);
    }
    let flat = D::flat(positions);
    let (x, y, z) = (xs[0], xs[1], xs[2]);
    // Four stored positions are three loads: [x0 y0 z0 x1] [y1 z1 x2 y2] [z2 x3 y3 z3].
    let pa = _mm256_setr_pd(x, y, z, x);
    let pb = _mm256_setr_pd(y, z, x, y);
    let pc = _mm256_setr_pd(z, x, y, z);
    let limit = _mm256_set1_pd(cutoff2);
    let (mut n, mut j) = (0, from);
    while j < end && n + 4 <= KEPT {
        let mask = if 3 * (j + 4) <= flat.len() {
            // SAFETY: in bounds, checked above. The group may reach past `end`
            // (those lanes are dropped below) but not past the array.
            let p = unsafe { flat.as_ptr().add(3 * j) };
            let (a, b, c) = unsafe { (_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4)), _mm256_loadu_pd(p.add(8))) };
            let (da, db, dc) = (_mm256_sub_pd(pa, a), _mm256_sub_pd(pb, b), _mm256_sub_pd(pc, c));
            let (sa, sb, sc) = (_mm256_mul_pd(da, da), _mm256_mul_pd(db, db), _mm256_mul_pd(dc, dc));
            let (xx, yy, zz) = columns(sa, sb, sc);
            within_mask(_mm256_add_pd(_mm256_add_pd(xx, yy), zz), limit)
        } else {
            last_of_array::<D>(positions, xs, (j, end), cutoff2)
        };
        let mut mask = mask & ((1u32 << (end - j).min(4)) - 1);
        while mask != 0 {
            kept[n] = (j + mask.trailing_zeros() as usize) as u32;
            n += 1;
            mask &= mask - 1;
        }
        j += 4;
    }
    (n, j.min(end))
}

/// Four 3-vectors stored one after another, read as three registers `[x0 y0 z0
/// x1] [y1 z1 x2 y2] [z2 x3 y3 z3]`, as columns: x = `[a0 a3 b2 c1]`, y = `[a1 b0 b3
/// c2]`, z = `[a2 b1 c0 c3]`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn columns(
    a: std::arch::x86_64::__m256d,
    b: std::arch::x86_64::__m256d,
    c: std::arch::x86_64::__m256d,
) -> (
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
) {
    use std::arch::x86_64::*;
    let x = _mm256_permute4x64_pd::<0b01_10_11_00>(_mm256_blend_pd::<0b0010>(_mm256_blend_pd::<0b0100>(a, b), c));
    let y = _mm256_permute_pd::<0b0101>(_mm256_blend_pd::<0b0100>(_mm256_blend_pd::<0b1001>(a, b), c));
    let z = _mm256_permute4x64_pd::<0b11_00_01_10>(_mm256_blend_pd::<0b1001>(_mm256_blend_pd::<0b0010>(a, b), c));
    (x, y, z)
}

/// The test of [`select_avx2`] as a lane mask, one candidate at a time, for the
/// group that would read past the array.
#[cfg(target_arch = "x86_64")]
#[inline(never)]
fn last_of_array<D: Dim>(positions: &[D::Vector], xs: D::Vector, (j, end): (usize, usize), cutoff2: f64) -> u32 {
    let mut mask = 0;
    for k in 0..end.min(j + 4) - j {
        let r = xs - positions[j + k];
        let r2 = r.dot(r);
        mask |= u32::from(within(r2, cutoff2)) << k;
    }
    mask
}

/// The particles side by side in [`lanes_avx2`].
#[cfg(target_arch = "x86_64")]
pub(crate) const LANES: usize = 4;

/// Up to [`LANES`] consecutive particles of a cell, their coordinates side by side
/// (lanes past `count` repeat the first particle, and are never reported).
#[cfg(target_arch = "x86_64")]
pub(crate) struct Lanes {
    x: std::arch::x86_64::__m256d,
    y: std::arch::x86_64::__m256d,
    z: std::arch::x86_64::__m256d,
    first: usize,
    count: usize,
}

#[cfg(target_arch = "x86_64")]
impl Lanes {
    /// Particles `first..first + count` (1 ≤ count ≤ 4) of `positions` (3D).
    ///
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(crate) unsafe fn new<D: Dim>(positions: &[D::Vector], first: usize, count: usize) -> Lanes {
        use std::arch::x86_64::*;
        assert!(D::D == 3 && (1..=LANES).contains(&count));
        let at = |l: usize| positions[first + if l < count { l } else { 0 }];
        let (a, b, c, d) = (at(0), at(1), at(2), at(3));
        Lanes {
            x: _mm256_setr_pd(a[0], b[0], c[0], d[0]),
            y: _mm256_setr_pd(a[1], b[1], c[1], d[1]),
            z: _mm256_setr_pd(a[2], b[2], c[2], d[2]),
            first,
            count,
        }
    }
}

/// The lanes that come before particle j, lane l being particle `first + l`: those
/// below `j - first`, and all four when j comes before `first`.
#[inline(always)]
pub(crate) fn lanes_before(first: usize, j: usize) -> u32 {
    (1u32 << j.wrapping_sub(first).min(LANES)) - 1
}

/// Four lanes' coordinates, or separations.
#[cfg(target_arch = "x86_64")]
pub(crate) type Columns = (
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
    std::arch::x86_64::__m256d,
);

/// The test of lanes at `xs` (the first particle in lane 0 being `first`) against
/// candidate j at `xj` (each coordinate in every lane): the separations `x_s - x_j`, `|r|² = (r_x² + r_y²) + r_z²`,
/// and the lanes of `valid` that [`within`] keeps, only those before j when `same`
/// (the lanes' own cell).
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn test_lanes(
    xs: Columns,
    xj: Columns,
    cutoff2: std::arch::x86_64::__m256d,
    valid: u32,
    same: bool,
    (first, j): (usize, usize),
) -> (Columns, std::arch::x86_64::__m256d, u32) {
    use std::arch::x86_64::*;
    let d = (
        _mm256_sub_pd(xs.0, xj.0),
        _mm256_sub_pd(xs.1, xj.1),
        _mm256_sub_pd(xs.2, xj.2),
    );
    let r2 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(d.0, d.0), _mm256_mul_pd(d.1, d.1)),
        _mm256_mul_pd(d.2, d.2),
    );
    let mut keep = unsafe { within_mask(r2, cutoff2) } & valid;
    if same {
        keep &= lanes_before(first, j);
    }
    (d, r2, keep)
}

/// For the particles i of `lanes` against the run `from..end` of candidates whose
/// image is shifted by `shift`: call `pair(l, j)` for every lane l and j with
/// `0 < |(x_i - shift) - x_j|² < cutoff2` (the same operations as [`select_scalar`],
/// with `x_s = x_i - shift`), and j > i when `same` (the particles' own cell), j by j
/// in ascending order, the lanes of a j in ascending order.
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn lanes_avx2<D: Dim>(
    positions: &[D::Vector],
    lanes: &Lanes,
    shift: D::Vector,
    (from, end): (usize, usize),
    same: bool,
    cutoff2: f64,
    mut pair: impl FnMut(usize, usize),
) {
    use std::arch::x86_64::*;
    assert!(D::D == 3 && end <= positions.len());
    let xs = (
        _mm256_sub_pd(lanes.x, _mm256_set1_pd(shift[0])),
        _mm256_sub_pd(lanes.y, _mm256_set1_pd(shift[1])),
        _mm256_sub_pd(lanes.z, _mm256_set1_pd(shift[2])),
    );
    let limit = _mm256_set1_pd(cutoff2);
    let valid = (1u32 << lanes.count) - 1;
    for j in from..end {
        let x = positions[j];
        let xj = (_mm256_set1_pd(x[0]), _mm256_set1_pd(x[1]), _mm256_set1_pd(x[2]));
        let (_, _, mut mask) = unsafe { test_lanes(xs, xj, limit, valid, same, (lanes.first, j)) };
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            pair(l, j);
        }
    }
}

/// [`select_scalar`] or [`select_avx2`], as `isa` says.
///
/// # Safety
/// `isa` must be one this processor runs ([`Isa::detect`]).
#[inline(always)]
pub(crate) unsafe fn select<D: Dim>(
    isa: Isa,
    positions: &[D::Vector],
    xs: D::Vector,
    range: (usize, usize),
    cutoff2: f64,
    kept: &mut [u32; KEPT],
) -> (usize, usize) {
    match isa {
        Isa::Scalar => select_scalar::<D>(positions, xs, range, cutoff2, kept),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the caller's promise.
        Isa::Avx2 => unsafe { select_avx2::<D>(positions, xs, range, cutoff2, kept) },
    }
}

/// Uniforms on [0, 1) from a xorshift generator seeded with `state` (for tests).
#[cfg(test)]
pub(crate) fn uniforms(mut state: u64) -> impl FnMut() -> f64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{Vect, D2, D3};

    /// Every j kept from `range`, calling [`select`] until it is done.
    fn all_of<D: Dim>(isa: Isa, pos: &[D::Vector], xs: D::Vector, (mut from, end): (usize, usize)) -> Vec<usize> {
        let mut out = vec![];
        let mut kept = [0; KEPT];
        while from < end {
            let (n, next) = unsafe { select::<D>(isa, pos, xs, (from, end), 1.0, &mut kept) };
            assert!(next > from, "no progress");
            out.extend(kept[..n].iter().map(|&j| j as usize));
            from = next;
        }
        out
    }

    /// Random positions around x_s, with an exact copy of x_s (r = 0), two at the
    /// cutoff exactly and a NaN: every form keeps the j that the rule keeps, in order,
    /// for every start and end, also when more are kept than one call holds.
    #[test]
    fn every_form_keeps_the_pairs_the_rule_keeps() {
        let mut next = uniforms(0x2545_f491_4f6c_dd1d);
        let xs = Vect([0.3, -0.2, 0.7]);
        let mut pos: Vec<Vect<3>> = (0..300)
            .map(|_| {
                Vect([
                    0.3 + 2.4 * next() - 1.2,
                    -0.2 + 2.4 * next() - 1.2,
                    0.7 + 2.4 * next() - 1.2,
                ])
            })
            .collect();
        pos[5] = xs;
        pos[17] = xs + Vect([1.0, 0.0, 0.0]);
        pos[18] = xs - Vect([0.0, 0.0, 1.0]);
        pos[19] = xs + Vect([0.0, 0.9999, 0.0]);
        pos[40] = Vect([f64::NAN, 0.0, 0.0]);
        // The rule, one candidate at a time.
        let test = |j: &usize| {
            let r = xs - pos[*j];
            let r2 = r.dot(r);
            !(r2 >= 1.0 || r2 == 0.0)
        };
        assert!(
            (0..pos.len()).filter(test).count() > 2 * KEPT,
            "too few kept to fill a call"
        );
        for first in 0..pos.len() {
            for end in first..=pos.len() {
                let want: Vec<usize> = (first..end).filter(test).collect();
                for isa in Isa::available() {
                    assert_eq!(
                        all_of::<D3>(isa, &pos, xs, (first, end)),
                        want,
                        "{isa:?} on {first}..{end}"
                    );
                }
            }
        }
        // 2D runs the scalar form under every name.
        let pos2: Vec<Vect<2>> = pos.iter().map(|p| Vect([p.0[0], p.0[1]])).collect();
        let xs2 = Vect([0.3, -0.2]);
        let want: Vec<usize> = (0..pos2.len())
            .filter(|&j| {
                let r = xs2 - pos2[j];
                let r2 = r.dot(r);
                !(r2 >= 1.0 || r2 == 0.0)
            })
            .collect();
        assert!(want.len() > KEPT);
        for isa in Isa::available() {
            assert_eq!(all_of::<D2>(isa, &pos2, xs2, (0, pos2.len())), want, "{isa:?} in 2D");
        }
    }
}
