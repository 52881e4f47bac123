//! Counter-based random numbers (MODEL.md §7).
//!
//! Every random number of a run is a pure function of (user seed, stream id, counter):
//! Philox4x32-10 (Salmon et al., SC'11, the Random123 generator) keyed by the seed and
//! a stream id from the registry [`Stream`], counted by (step, stage, block, tag_min,
//! tag_max) for a pair, or (step, stage, block, tag) for one particle. The same pair
//! therefore draws the same numbers whichever side computes it, whatever the thread
//! count and neighbour order, and a restart continues the same stream. There is no
//! generator state to save.
//!
//! One Philox block gives four 32-bit words; [`normals4`] turns them into four
//! standard normals by two Box–Muller transforms.

/// The registry of random streams: every source of randomness has its own id here,
/// so that no two sources can ever share numbers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum Stream {
    /// Pair noise of the friction–noise pair interaction (both integrators).
    PairNoise = 1,
    /// Initial positions.
    InitialPositions = 2,
    /// Initial velocities and spins.
    InitialVelocities = 3,
    /// Initial particle types.
    InitialTypes = 4,
}

const PHILOX_M0: u32 = 0xD251_1F53;
const PHILOX_M1: u32 = 0xCD9E_8D57;
const PHILOX_W0: u32 = 0x9E37_79B9;
const PHILOX_W1: u32 = 0xBB67_AE85;

#[inline(always)]
fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = (a as u64) * (b as u64);
    ((p >> 32) as u32, p as u32)
}

/// Philox4x32 with 10 rounds: the bijection of counter `ctr` under key `key`.
///
/// ```
/// use fpmd_core::rng::philox4x32_10;
/// // Random123 known-answer vector (kat_vectors, philox4x32_10, all zero).
/// assert_eq!(
///     philox4x32_10([0, 0, 0, 0], [0, 0]),
///     [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
/// );
/// ```
#[inline(always)]
pub fn philox4x32_10(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = ctr;
    let mut k = key;
    for round in 0..10 {
        if round > 0 {
            k[0] = k[0].wrapping_add(PHILOX_W0);
            k[1] = k[1].wrapping_add(PHILOX_W1);
        }
        let (hi0, lo0) = mulhilo(PHILOX_M0, c[0]);
        let (hi1, lo1) = mulhilo(PHILOX_M1, c[2]);
        c = [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0];
    }
    c
}

/// A uniform number in (0, 1], never 0, from 32 random bits.
#[inline(always)]
pub fn uniform_open0(x: u32) -> f64 {
    (x as f64 + 1.0) * (1.0 / 4_294_967_296.0)
}

/// A uniform number in [0, 1) from 32 random bits.
#[inline(always)]
pub fn uniform(x: u32) -> f64 {
    x as f64 * (1.0 / 4_294_967_296.0)
}

/// Four independent standard normals from one Philox block (two Box–Muller pairs).
#[inline(always)]
pub fn normals4(w: [u32; 4]) -> [f64; 4] {
    let (a0, a1) = box_muller(w[0], w[1]);
    let (b0, b1) = box_muller(w[2], w[3]);
    [a0, a1, b0, b1]
}

#[inline(always)]
fn box_muller(u: u32, v: u32) -> (f64, f64) {
    let r = (-2.0 * uniform_open0(u).ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * uniform(v)).sin_cos();
    (r * c, r * s)
}

/// A keyed generator: the user seed and one stream of the registry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rng {
    key: [u32; 2],
}

impl Rng {
    /// The generator of `stream` for the user seed `seed`.
    pub fn new(seed: u64, stream: Stream) -> Self {
        // The stream id occupies the top byte of the second key word, so that streams
        // of one seed never coincide; seeds differing only there are not supported
        // (seeds are documented as < 2^56).
        let hi = (seed >> 32) as u32 ^ ((stream as u32) << 24);
        Rng { key: [seed as u32, hi] }
    }

    /// The raw block at an explicit counter.
    #[inline(always)]
    pub fn block(&self, ctr: [u32; 4]) -> [u32; 4] {
        philox4x32_10(ctr, self.key)
    }

    /// Four normals for the pair (tag_a, tag_b), in either order, at (step, stage,
    /// block). Symmetric in the two tags by construction.
    #[inline(always)]
    pub fn pair_normals(&self, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> [f64; 4] {
        let (lo, hi) = if tag_a < tag_b { (tag_a, tag_b) } else { (tag_b, tag_a) };
        normals4(self.block(Self::counter(step, stage, block, lo, hi)))
    }

    /// One normal for the pair (tag_a, tag_b): the first of [`Rng::pair_normals`],
    /// at half the cost (one logarithm and one cosine).
    #[inline(always)]
    pub fn pair_normal(&self, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> f64 {
        let (lo, hi) = if tag_a < tag_b { (tag_a, tag_b) } else { (tag_b, tag_a) };
        let w = self.block(Self::counter(step, stage, block, lo, hi));
        (-2.0 * uniform_open0(w[0]).ln()).sqrt() * (std::f64::consts::TAU * uniform(w[1])).cos()
    }

    /// Four normals for one particle, at (step, stage, block).
    #[inline(always)]
    pub fn particle_normals(&self, step: u64, stage: u8, block: u8, tag: u32) -> [f64; 4] {
        normals4(self.block(Self::counter(step, stage, block, tag, u32::MAX)))
    }

    /// Four uniform numbers in [0, 1) for one particle, at (step, stage, block).
    pub fn particle_uniforms(&self, step: u64, stage: u8, block: u8, tag: u32) -> [f64; 4] {
        self.block(Self::counter(step, stage, block, tag, u32::MAX))
            .map(uniform)
    }

    #[inline(always)]
    fn counter(step: u64, stage: u8, block: u8, a: u32, b: u32) -> [u32; 4] {
        // 48 bits of step, 8 of stage, 8 of block.
        let word1 = ((step >> 32) as u32 & 0xFFFF) << 16 | (stage as u32) << 8 | block as u32;
        [step as u32, word1, a, b]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random123_known_answers() {
        assert_eq!(
            philox4x32_10([0; 4], [0; 2]),
            [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8]
        );
        assert_eq!(
            philox4x32_10([u32::MAX; 4], [u32::MAX; 2]),
            [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd]
        );
        assert_eq!(
            philox4x32_10(
                [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
                [0xa4093822, 0x299f31d0]
            ),
            [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1]
        );
    }

    #[test]
    fn pair_numbers_do_not_depend_on_order() {
        let rng = Rng::new(42, Stream::PairNoise);
        assert_eq!(rng.pair_normals(7, 0, 0, 3, 9), rng.pair_normals(7, 0, 0, 9, 3));
        assert_eq!(rng.pair_normal(7, 0, 0, 3, 9), rng.pair_normals(7, 0, 0, 9, 3)[0]);
        assert_ne!(rng.pair_normals(7, 0, 0, 3, 9), rng.pair_normals(8, 0, 0, 3, 9));
        assert_ne!(
            Rng::new(42, Stream::PairNoise).block([1, 2, 3, 4]),
            Rng::new(42, Stream::InitialVelocities).block([1, 2, 3, 4])
        );
    }

    #[test]
    fn normals_have_unit_variance_and_no_correlation() {
        // 4e5 normals: the standard error of the mean is 1.6e-3, of the variance 2.2e-3.
        let rng = Rng::new(1, Stream::PairNoise);
        let n = 100_000u32;
        let (mut s1, mut s2, mut s4, mut c01) = (0.0, 0.0, 0.0, 0.0);
        for t in 0..n {
            let x = rng.particle_normals(0, 0, 0, t);
            for v in x {
                s1 += v;
                s2 += v * v;
                s4 += v * v * v * v;
            }
            c01 += x[0] * x[1] + x[2] * x[3];
        }
        let m = 4.0 * n as f64;
        assert!((s1 / m).abs() < 4.0 * (1.0 / m).sqrt());
        assert!((s2 / m - 1.0).abs() < 4.0 * (2.0 / m).sqrt());
        // Fourth moment of a normal is 3, its variance 96.
        assert!((s4 / m - 3.0).abs() < 4.0 * (96.0 / m).sqrt());
        assert!((c01 / (m / 2.0)).abs() < 4.0 * (1.0 / (m / 2.0)).sqrt());
    }
}
