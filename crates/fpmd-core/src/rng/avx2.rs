//! The pair normals of four pairs at once, with AVX2: the same numbers, to the bit, as
//! [`Rng::pair_normal`] and [`Rng::pair_normals`] of each pair.
//!
//! Philox4x32-10 runs on the four counters side by side, one 32-bit word of each in a
//! 64-bit lane, where `_mm256_mul_epu32` gives the four 64-bit products of a round in
//! one instruction. A lane's upper 32 bits may hold the high half of a product: only
//! the products read them, and a product reads the lower 32 bits alone, so the words
//! are masked once, at the end. The ziggurat's fast path follows lane by lane in the
//! same integer and floating-point operations as the scalar sampler (the conversion of
//! the 53-bit integer is exact in both); a lane whose draw leaves the fast path takes
//! the scalar sampler, which then gives its normal or normals whole.

use super::{Attempt, RetryStream, Rng, PHILOX_M0, PHILOX_M1, PHILOX_W0, PHILOX_W1, SECOND_BLOCK, ZIGGURAT};
use std::arch::x86_64::*;

/// The round keys of one generator, broadcast: rounds 0–9, words 0 and 1.
#[derive(Clone, Copy)]
pub(crate) struct Keys([[__m256i; 2]; 10]);

impl Keys {
    /// # Safety
    /// The processor must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(crate) unsafe fn new(rng: &Rng) -> Keys {
        let mut k = rng.key;
        let mut out = [[_mm256_setzero_si256(); 2]; 10];
        for (round, keys) in out.iter_mut().enumerate() {
            if round > 0 {
                k[0] = k[0].wrapping_add(PHILOX_W0);
                k[1] = k[1].wrapping_add(PHILOX_W1);
            }
            *keys = [_mm256_set1_epi64x(k[0] as i64), _mm256_set1_epi64x(k[1] as i64)];
        }
        Keys(out)
    }
}

/// Philox4x32-10 of four counters `[c0, c1, c2[l], c3[l]]` (words in 64-bit lanes):
/// the four output words, each lane's in its lower 32 bits (upper bits undefined).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn philox4(keys: &Keys, words: [__m256i; 4]) -> [__m256i; 4] {
    let (m0, m1) = (
        _mm256_set1_epi64x(PHILOX_M0 as i64),
        _mm256_set1_epi64x(PHILOX_M1 as i64),
    );
    let [mut c0, mut c1, mut c2, mut c3] = words;
    for [k0, k1] in keys.0 {
        let p0 = _mm256_mul_epu32(m0, c0);
        let p1 = _mm256_mul_epu32(m1, c2);
        let hi0 = _mm256_srli_epi64::<32>(p0);
        let hi1 = _mm256_srli_epi64::<32>(p1);
        c0 = _mm256_xor_si256(_mm256_xor_si256(hi1, c1), k0);
        c1 = p1;
        c2 = _mm256_xor_si256(_mm256_xor_si256(hi0, c3), k1);
        c3 = p0;
    }
    [c0, c1, c2, c3]
}

/// The fast-path results of four ziggurat attempts from words `lo` and `hi` (lower 32
/// bits of each lane), and the lanes (bits 0–3) that took it.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn attempts(lo: __m256i, hi: __m256i) -> (__m256d, u32) {
    let low32 = _mm256_set1_epi64x(0xFFFF_FFFF);
    let (lo, hi) = (_mm256_and_si256(lo, low32), _mm256_and_si256(hi, low32));
    let layer = _mm256_and_si256(lo, _mm256_set1_epi64x(0xFF));
    let sign = _mm256_slli_epi64::<63>(_mm256_srli_epi64::<8>(lo));
    let uniform = _mm256_or_si256(_mm256_slli_epi64::<21>(hi), _mm256_srli_epi64::<11>(lo));
    // The table of (bound, scale) pairs, gathered by byte offset.
    let table = &ZIGGURAT.fast;
    let base = table.as_ptr().cast::<u8>();
    let offset = _mm256_slli_epi64::<4>(layer);
    debug_assert_eq!(std::mem::size_of::<(u64, f64)>(), 16);
    let bound_at = std::mem::offset_of!((u64, f64), 0);
    let scale_at = std::mem::offset_of!((u64, f64), 1);
    // SAFETY: layer < 256 entries of 16 bytes.
    let bound = unsafe { _mm256_i64gather_epi64::<1>(base.add(bound_at).cast::<i64>(), offset) };
    let scale = unsafe { _mm256_i64gather_pd::<1>(base.add(scale_at).cast::<f64>(), offset) };
    // m < k_i, as signed 64-bit numbers (both are below 2^53).
    let fast = _mm256_movemask_pd(_mm256_castsi256_pd(_mm256_cmpgt_epi64(bound, uniform))) as u32;
    // m as f64, exactly: its upper 21 and lower 32 bits each through the 2^52 trick.
    let magic = _mm256_set1_epi64x(0x4330_0000_0000_0000);
    let two52 = _mm256_set1_pd(4_503_599_627_370_496.0);
    let as_f64 = |v: __m256i| _mm256_sub_pd(_mm256_castsi256_pd(_mm256_or_si256(v, magic)), two52);
    let upper = as_f64(_mm256_srli_epi64::<32>(uniform));
    let lower = as_f64(_mm256_and_si256(uniform, low32));
    let m = _mm256_add_pd(_mm256_mul_pd(upper, _mm256_set1_pd(4_294_967_296.0)), lower);
    let magnitude = _mm256_mul_pd(m, scale);
    (_mm256_or_pd(magnitude, _mm256_castsi256_pd(sign)), fast)
}

/// The counters of four pairs at (step, stage, block 0, extra-block `extra`): words 0
/// and 1 broadcast, the smaller and larger tags from `lo` and `hi` (64-bit lanes).
#[target_feature(enable = "avx2")]
#[inline]
fn counters(step: u64, stage: u8, extra: u32, lo: __m256i, hi: __m256i) -> [__m256i; 4] {
    let c = Rng::extra_block(Rng::counter(step, stage, 0, 0, 0), extra);
    [_mm256_set1_epi64x(c[0] as i64), _mm256_set1_epi64x(c[1] as i64), lo, hi]
}

/// The lower 32 bits of each 64-bit lane of `v` (tags, or Philox words).
#[target_feature(enable = "avx2")]
#[inline]
fn lanes_of(v: __m256i) -> [u32; 4] {
    let mut out = [0u64; 4];
    // SAFETY: four u64.
    unsafe { _mm256_storeu_si256(out.as_mut_ptr().cast::<__m256i>(), v) };
    out.map(|t| t as u32)
}

/// [`Rng::pair_normal`] of the four pairs `(lo, hi)` (lane by lane, 64-bit lanes,
/// `lo < hi < 2^32`) at (step, stage, block 0), for the lanes in `valid` (bits 0–3;
/// the others are undefined).
///
/// # Safety
/// The processor must have AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn pair_normal4(
    rng: &Rng,
    keys: &Keys,
    (step, stage): (u64, u8),
    lo: __m256i,
    hi: __m256i,
    valid: u32,
) -> __m256d {
    let w = unsafe { philox4(keys, counters(step, stage, 0, lo, hi)) };
    let (x, fast) = unsafe { attempts(w[0], w[1]) };
    let slow = valid & !fast;
    if slow == 0 {
        return x;
    }
    let mut out = [0.0; 4];
    // SAFETY: four f64.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), x) };
    let (lo, hi, w0, w1) = (lanes_of(lo), lanes_of(hi), lanes_of(w[0]), lanes_of(w[1]));
    for (l, o) in out.iter_mut().enumerate() {
        if slow >> l & 1 == 1 {
            // The scalar sampler from this first attempt (`Rng::finish_one`
            // without drawing it again).
            let counter = Rng::counter(step, stage, 0, lo[l], hi[l]);
            *o = ZIGGURAT.finish(Attempt::new(w0[l], w1[l]), &mut RetryStream::new(rng, counter));
        }
    }
    unsafe { _mm256_loadu_pd(out.as_ptr()) }
}

/// The first three of [`Rng::pair_normals`] of the four pairs `(lo, hi)` (as for
/// [`pair_normal4`]) at (step, stage, block 0): normal k of every lane in element k,
/// for the lanes in `valid`. The fourth normal's draw comes after the first three's
/// and changes none of them, so it is left out: a lane takes the scalar sampler only
/// when one of the three leaves the fast path, and then only for those that did.
///
/// # Safety
/// The processor must have AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn pair_normals4(
    rng: &Rng,
    keys: &Keys,
    (step, stage): (u64, u8),
    lo: __m256i,
    hi: __m256i,
    valid: u32,
) -> [__m256d; 3] {
    let a = unsafe { philox4(keys, counters(step, stage, 0, lo, hi)) };
    let b = unsafe { philox4(keys, counters(step, stage, SECOND_BLOCK, lo, hi)) };
    let (x0, f0) = unsafe { attempts(a[0], a[1]) };
    let (x1, f1) = unsafe { attempts(a[2], a[3]) };
    let (x2, f2) = unsafe { attempts(b[0], b[1]) };
    let slow = valid & !(f0 & f1 & f2);
    if slow == 0 {
        return [x0, x1, x2];
    }
    let mut out = [[0.0; 4]; 3];
    for (o, x) in out.iter_mut().zip([x0, x1, x2]) {
        unsafe { _mm256_storeu_pd(o.as_mut_ptr(), x) };
    }
    let (lo, hi) = (lanes_of(lo), lanes_of(hi));
    let words = [a[0], a[1], a[2], a[3], b[0], b[1]].map(|w| lanes_of(w));
    for l in 0..4 {
        if slow >> l & 1 == 1 {
            // The scalar sampler for the attempts that left the fast path, in order,
            // from one retry stream (`Rng::finish_attempts` without drawing them
            // again, nor redoing those that stayed on it).
            let mut retry = RetryStream::new(rng, Rng::counter(step, stage, 0, lo[l], hi[l]));
            for (k, fast) in [f0, f1, f2].into_iter().enumerate() {
                if fast >> l & 1 == 0 {
                    let attempt = Attempt::new(words[2 * k][l], words[2 * k + 1][l]);
                    out[k][l] = ZIGGURAT.finish(attempt, &mut retry);
                }
            }
        }
    }
    out.map(|o| unsafe { _mm256_loadu_pd(o.as_ptr()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Stream;

    fn lanes(v: __m256d) -> [f64; 4] {
        let mut out = [0.0; 4];
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
        out
    }

    /// Four pairs at a time give each pair's scalar normal, and its first three
    /// normals, to the bit, over enough pairs (20 000 draws) that hundreds leave the
    /// fast path, second and third normals too and some pairs' two at once, at steps
    /// with and without high step bits; only the valid lanes count.
    #[test]
    fn four_pairs_at_a_time_are_the_scalar_normals() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let rng = Rng::new(0x1234_5678_9abc, Stream::PairNoise);
        let keys = unsafe { Keys::new(&rng) };
        let (mut slow, mut later, mut several) = (0, 0, 0);
        for (step, stage) in [(0u64, 0u8), (77, 1), ((3u64 << 32) + 5, 2)] {
            for g in 0..1700u32 {
                let lo = [g, 3 * g + 1, 5 * g + 2, 7 * g];
                let hi = lo.map(|t| t + 1 + (t % 97));
                let valid = [0b1111, 0b0111, 0b0001][g as usize % 3];
                let wide =
                    |t: [u32; 4]| unsafe { _mm256_setr_epi64x(t[0] as i64, t[1] as i64, t[2] as i64, t[3] as i64) };
                let (vlo, vhi) = (wide(lo), wide(hi));
                let one = lanes(unsafe { pair_normal4(&rng, &keys, (step, stage), vlo, vhi, valid) });
                let three = unsafe { pair_normals4(&rng, &keys, (step, stage), vlo, vhi, valid) }.map(lanes);
                for l in (0..4).filter(|l| valid >> l & 1 == 1) {
                    let want = rng.pair_normal(step, stage, 0, lo[l], hi[l]);
                    assert_eq!(one[l].to_bits(), want.to_bits(), "pair_normal {step} {g} {l}");
                    let want4 = rng.pair_normals(step, stage, 0, lo[l], hi[l]);
                    for k in 0..3 {
                        assert_eq!(
                            three[k][l].to_bits(),
                            want4[k].to_bits(),
                            "pair_normals {step} {g} {l} {k}"
                        );
                    }
                    let fast = |lo: u32, hi: u32| ZIGGURAT.fast_path(super::super::Attempt::new(lo, hi)).is_some();
                    let counter = Rng::counter(step, stage, 0, lo[l], hi[l]);
                    let (w, v) = (rng.block(counter), rng.block(Rng::extra_block(counter, SECOND_BLOCK)));
                    let left = [!fast(w[0], w[1]), !fast(w[2], w[3]), !fast(v[0], v[1])];
                    slow += usize::from(left[0]);
                    // Lanes where a later normal than the first left the fast path, and
                    // where more than one did (they share the retry stream).
                    later += usize::from(left[1] || left[2]);
                    several += usize::from(left.iter().filter(|&&x| x).count() > 1);
                }
            }
        }
        assert!(slow > 30, "only {slow} draws left the fast path");
        assert!(later > 60, "only {later} second or third normals left the fast path");
        assert!(several > 0, "no pair had two normals leave the fast path");
    }
}
