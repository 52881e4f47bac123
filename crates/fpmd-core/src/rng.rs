//! Counter-based random numbers (docs/model.md §7).
//!
//! Every random number of a run is a pure function of (user seed, stream id, counter):
//! Philox4x32-10 (Salmon et al., SC'11, the Random123 generator) keyed by the seed and
//! a stream id from the registry [`Stream`], counted by (step, stage, block, tag_min,
//! tag_max) for a pair, or (step, stage, block, tag) for one particle. The same pair
//! therefore draws the same numbers whichever side computes it, whatever the thread
//! count and neighbour order, and a restart continues the same stream. There is no
//! generator state to save.
//!
//! # Counter layout
//!
//! The key is `[seed bits 0–31, seed bits 32–55 | stream id << 24]`. The counter is
//! four 32-bit words:
//!
//! | word | contents |
//! |---|---|
//! | 0 | step bits 0–31 |
//! | 1 | bits 24–31: extra block `e`; 16–23: step bits 32–39; 8–15: stage; 0–7: block |
//! | 2 | the smaller tag (a pair), or the tag (a particle) |
//! | 3 | the larger tag (a pair), or `u32::MAX` (a particle) |
//!
//! The step is counted modulo 2^40 (10^12 steps). `block` is the caller's: it numbers
//! the draws of one (step, stage, tags), any value 0–255. The extra-block index `e`
//! belongs to this module: every draw the caller asks for starts at `e = 0`, and the
//! normal samplers below take further blocks of the same draw at `e = 1, 2, …, 255`,
//! which no other number uses. (Taking `e` from the step rather than from the block
//! byte keeps the caller's block whole: the retry blocks of blocks 0, 1 and 2 of one
//! pair must differ, and a 7-bit block field could not also hold a retry counter.)
//! With `e = 0` and a step below 2^40 this is the counter of earlier versions, so the
//! uniform numbers ([`Rng::particle_uniforms`]) are unchanged.
//!
//! # Standard normals: the ziggurat
//!
//! Normals come from the ziggurat method of Marsaglia & Tsang, "The Ziggurat Method for
//! Generating Random Variables", J. Stat. Softw. 5(8) (2000), with the tail and the
//! wedges handled exactly, and the bits split as Doornik, "An Improved Ziggurat Method
//! to Generate Normal Random Samples" (2005), advises.
//!
//! With `f(x) = exp(-x²/2)` on `x ≥ 0`, the region under `f` is covered by
//! `N = 256` horizontal layers of equal area `v`. Layer 0, the base, is the rectangle
//! `[0, r] × [0, f(r)]` plus the tail `x > r`; layer `i ≥ 1` is the rectangle
//! `[0, x_i] × [f_i, f_{i+1}]` with `f_i = f(x_i)`. The edges follow from
//!
//! ```text
//! v = r f(r) + ∫_r^∞ f(t) dt,    x_0 = v / f(r),    x_1 = r,    f_0 = 0,
//! f_{i+1} = f_i + v / x_i,       x_{i+1} = sqrt(-2 ln f_{i+1})    (1 ≤ i ≤ N - 2),
//! x_N = 0,                       f_N = 1,
//! ```
//!
//! and `r` is the root that closes the top layer, `x_{N-1} (1 - f_{N-1}) = v`:
//! `r = 3.6541528853610088` for 256 layers (found by bisection on `r` of
//! `f_{N-1} + v/x_{N-1} - 1`, the recurrence run at 50 digits with mpmath), giving
//! `v = 4.928673233974655e-3`.
//! The tail integral is `f(r) R(r)` with Laplace's continued fraction for Mills' ratio,
//! `R(x) = 1/(x + 1/(x + 2/(x + 3/(x + …))))`. The tables are computed once, on first
//! use; a test checks them against these equations.
//!
//! One attempt takes 64 random bits, two words `lo, hi`: the layer `i = lo & 0xFF`,
//! the sign `(lo >> 8) & 1`, and the 53-bit integer `m = hi << 21 | lo >> 11`, a
//! uniform `u = m 2^-53` of resolution 2^-53. The three come from disjoint bits. In
//! Marsaglia & Tsang's version the layer is the low 7 bits of the very integer that
//! gives the uniform, so the uniform is not independent of the layer, a correlation
//! that Doornik found to fail empirical tests.
//!
//! * **Fast path** (98.5% of attempts): if `m < k_i ≈ 2^53 x_{i+1} / x_i` (exactly:
//!   the `m` whose rounded `m (x_i 2^-53)` is at most `x_{i+1}`), then
//!   `x = m (x_i 2^-53) ≤ x_{i+1}` lies under `f` whatever the height in the layer:
//!   return `±x`. One integer compare, one conversion, one product.
//! * **Tail** (layer 0, `x ≥ r`): Marsaglia's method (Ann. Math. Stat. 35, 1964):
//!   `a = -ln(U_1)/r`, `b = -ln(U_2)` with `U_1, U_2` uniform on (0, 1]; accept `r + a`
//!   when `2b > a²`, else draw again (accepts 94%). This samples the density `∝ f` on
//!   `x > r` exactly.
//! * **Wedge** (layer `i ≥ 1`, `x_{i+1} ≤ x < x_i`): draw the height
//!   `y = f_i + U (f_{i+1} - f_i)` and accept `±x` when `y < f(x)`.
//! * **Rejected**: a new attempt, with a new layer, sign and uniform.
//!
//! Each attempt is a point uniform in the `2N v` area of the layers (both signs); the
//! accepted ones are uniform under `±f`, so the result is exactly a standard normal.
//! On average an attempt is accepted with probability `sqrt(π/2) / (N v)` = 99.33%.
//!
//! # Which bits each draw uses
//!
//! * [`Rng::pair_normal`] (one normal, the hot path of central DPD): the first two words
//!   of the block at `e = 0`. One Philox block when the first attempt is accepted.
//! * [`Rng::pair_normals`] and [`Rng::particle_normals`] (four normals): lanes 0 and 1
//!   take words 0–1 and 2–3 of the block at `e = 0`, lanes 2 and 3 those of the block
//!   at `e = 1`. Two Philox blocks: 32 bits per normal cannot hold an 8-bit layer, a
//!   sign and an independent 2^-31 uniform (that is 40 bits).
//! * **The retry stream**: the words of the blocks at `e = 2, 3, …, 255`, in order, are
//!   a stream shared by the lanes of one draw that need more bits. The lanes whose
//!   first attempt is not accepted on the fast path finish one after the other, lane 0
//!   first, each taking from the stream what it needs: two words (53 bits, as above)
//!   per uniform of a wedge or tail and per new attempt. Lane 0 reads the stream first
//!   in either draw, so `pair_normal` equals `pair_normals[0]` always. Where a lane
//!   starts in the stream depends on the earlier lanes, but only through a stopping
//!   time of an independent sequence: the words after it are still independent and
//!   uniform, so the lanes stay independent exact normals. Running out of the 254
//!   retry blocks would take hundreds of rejections in a row (probability below
//!   10^-290); the sampler then panics rather than reuse numbers.
//!
//! # Platform independence
//!
//! The sampler uses integer operations and IEEE-754 `+ − × ÷ √`, which are correctly
//! rounded, and Rust never fuses a product and a sum into an FMA behind one's back.
//! The exponentials and logarithms of the tables, the wedges and the tail are this
//! module's own (`portable_exp`, `portable_ln`: range reduction and a series, with the
//! same operations), not the platform's libm, whose last bit may differ between
//! versions. So every normal is bit-identical on every platform.

use std::sync::LazyLock;

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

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
    /// The positions of the frozen particles of walls.
    WallParticles = 5,
    /// The positions of the constituents of rigid bodies.
    BodyParticles = 6,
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

/// Number of ziggurat layers; the layer index is 8 bits of an attempt.
const LAYERS: usize = 256;

/// `r = x_1`, the start of the tail, for 256 layers (module docs): the f64 nearest to
/// 3.65415288536100877164543, the root found by bisection at 50 digits.
const ZIGGURAT_R: f64 = 3.654_152_885_361_009;

/// 2^53 and 2^-53: the scale of the 53-bit uniforms.
const TWO_POW_53: f64 = 9_007_199_254_740_992.0;
const TWO_POW_MINUS_53: f64 = 1.0 / TWO_POW_53;

/// Extra-block index (counter word 1, bits 24–31) of the second block of a
/// four-normal draw.
const SECOND_BLOCK: u32 = 1;
/// The retry stream of a draw is the blocks at extra-block index 2 to 255.
const FIRST_RETRY_BLOCK: u32 = 2;
const LAST_RETRY_BLOCK: u32 = 255;

/// The tables of the 256-layer ziggurat for `f(x) = exp(-x²/2)` (module docs).
struct Ziggurat {
    /// Per layer `i`: the fast-path bound `k_i ≈ 2^53 x_{i+1} / x_i` on the 53-bit
    /// integer (exactly: the `m` below it are those whose rounded `m x_i 2^-53` is at
    /// most `x_{i+1}`), and the scale `x_i 2^-53` that turns `m` into `x`. Side by
    /// side, as the fast path reads both.
    fast: [(u64, f64); LAYERS],
    /// The layer edges `x_0 … x_N` (`x_0 = v / f(r)`, `x_1 = r`, `x_N = 0`).
    x: [f64; LAYERS + 1],
    /// The layer bottoms `f_0 … f_N` (`f_0 = 0`, `f_i = f(x_i)` for `i ≥ 1`, `f_N = 1`).
    f: [f64; LAYERS + 1],
    /// The common area `v` of the layers (read by the tables' test).
    #[cfg_attr(not(test), allow(dead_code))]
    area: f64,
}

static ZIGGURAT: LazyLock<Ziggurat> = LazyLock::new(Ziggurat::new);

impl Ziggurat {
    fn new() -> Self {
        let r = ZIGGURAT_R;
        let f_r = portable_exp(-0.5 * r * r);
        let area = r * f_r + f_r * mills_ratio(r);
        let mut x = [0.0; LAYERS + 1];
        let mut f = [0.0; LAYERS + 1];
        x[0] = area / f_r;
        x[1] = r;
        f[1] = f_r;
        for i in 1..LAYERS - 1 {
            // The layer above starts where this one, of width x_i, has area v.
            f[i + 1] = f[i] + area / x[i];
            x[i + 1] = (-2.0 * portable_ln(f[i + 1])).sqrt();
        }
        x[LAYERS] = 0.0;
        f[LAYERS] = 1.0;
        let fast = std::array::from_fn(|i| {
            let scale = x[i] * TWO_POW_MINUS_53;
            // k_i = floor(2^53 x_{i+1} / x_i), made exact for the rounded product: the m
            // with m × scale ≤ x_{i+1} in floating point are exactly those below k_i
            // (rounding is monotone, so they are a prefix).
            let mut bound = ((x[i + 1] / x[i]) * TWO_POW_53) as u64;
            while bound > 0 && (bound - 1) as f64 * scale > x[i + 1] {
                bound -= 1;
            }
            while (bound as f64) < TWO_POW_53 && bound as f64 * scale <= x[i + 1] {
                bound += 1;
            }
            (bound, scale)
        });
        Ziggurat { fast, x, f, area }
    }

    /// The fast path of one attempt: `Some(±x)` when the point lies in the part of
    /// its layer that is under the curve at every height.
    #[inline(always)]
    fn fast_path(&self, attempt: Attempt) -> Option<f64> {
        let (bound, scale) = self.fast[attempt.layer];
        (attempt.uniform < bound).then(|| attempt.signed(attempt.magnitude(scale)))
    }

    /// A normal from an attempt that may have missed the fast path: the tail, the
    /// wedge, and new attempts from the retry stream until one is accepted.
    fn finish(&self, first: Attempt, retry: &mut RetryStream) -> f64 {
        let mut attempt = first;
        loop {
            if let Some(x) = self.fast_path(attempt) {
                return x;
            }
            let layer = attempt.layer;
            if layer == 0 {
                return attempt.signed(self.tail(retry));
            }
            let x = attempt.magnitude(self.fast[layer].1);
            let height = self.f[layer] + retry.uniform() * (self.f[layer + 1] - self.f[layer]);
            if height < portable_exp(-0.5 * x * x) {
                return attempt.signed(x);
            }
            attempt = retry.attempt();
        }
    }

    /// A sample of the density `∝ f` on `x > r` (Marsaglia 1964).
    fn tail(&self, retry: &mut RetryStream) -> f64 {
        let r = self.x[1];
        loop {
            let a = -portable_ln(retry.uniform_open0()) / r;
            let b = -portable_ln(retry.uniform_open0());
            if b + b > a * a {
                return r + a;
            }
        }
    }
}

/// One ziggurat attempt, from 64 random bits split into disjoint fields (module docs).
#[derive(Clone, Copy, Debug)]
struct Attempt {
    /// The layer, 0–255: bits 0–7 of the first word.
    layer: usize,
    /// The sign, in the position of an f64's sign bit: bit 8 of the first word.
    sign: u64,
    /// The uniform `m` of `u = m 2^-53`: the second word, above bits 11–31 of the
    /// first.
    uniform: u64,
}

impl Attempt {
    #[inline(always)]
    fn new(lo: u32, hi: u32) -> Self {
        Attempt {
            layer: (lo & 0xFF) as usize,
            sign: ((lo >> 8) & 1) as u64,
            uniform: (hi as u64) << 21 | (lo >> 11) as u64,
        }
    }

    /// `m` times the layer's scale: exact conversion (m < 2^53, and the signed
    /// conversion is one instruction), one rounding.
    #[inline(always)]
    fn magnitude(self, scale: f64) -> f64 {
        self.uniform as i64 as f64 * scale
    }

    #[inline(always)]
    fn signed(self, magnitude: f64) -> f64 {
        f64::from_bits(magnitude.to_bits() | self.sign << 63)
    }
}

/// The retry stream of one draw (module docs): the words of the blocks at extra-block
/// index 2, 3, …, 255 of its counter, in order, computed only when needed.
struct RetryStream<'a> {
    rng: &'a Rng,
    counter: [u32; 4],
    /// The extra-block index of `words`.
    extra: u32,
    words: [u32; 4],
    /// The next unread word of `words`; 4 when they are spent.
    next: usize,
}

impl<'a> RetryStream<'a> {
    fn new(rng: &'a Rng, counter: [u32; 4]) -> Self {
        RetryStream {
            rng,
            counter,
            extra: FIRST_RETRY_BLOCK - 1,
            words: [0; 4],
            next: 4,
        }
    }

    fn word(&mut self) -> u32 {
        if self.next == 4 {
            self.extra += 1;
            assert!(
                self.extra <= LAST_RETRY_BLOCK,
                "ziggurat: the retry stream of counter {:?} is spent (probability below 1e-290)",
                self.counter
            );
            self.words = self.rng.block(Rng::extra_block(self.counter, self.extra));
            self.next = 0;
        }
        self.next += 1;
        self.words[self.next - 1]
    }

    /// 53 random bits from two words.
    fn bits53(&mut self) -> u64 {
        let (lo, hi) = (self.word(), self.word());
        (hi as u64) << 21 | (lo >> 11) as u64
    }

    /// A uniform number in [0, 1), resolution 2^-53.
    fn uniform(&mut self) -> f64 {
        self.bits53() as i64 as f64 * TWO_POW_MINUS_53
    }

    /// A uniform number in (0, 1], never 0, resolution 2^-53.
    fn uniform_open0(&mut self) -> f64 {
        (self.bits53() + 1) as i64 as f64 * TWO_POW_MINUS_53
    }

    fn attempt(&mut self) -> Attempt {
        let (lo, hi) = (self.word(), self.word());
        Attempt::new(lo, hi)
    }
}

/// `ln 2` split so that `k ln2_hi` is exact for `|k| < 2^20` (fdlibm's constants,
/// bits 0x3fe62e42fee00000 and 0x3dea39ef35793c76).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;

/// `exp(x)` for `-708 < x < 709`, from `+ − ×` only (so the same on every platform):
/// `x = k ln 2 + t` with `|t| ≤ ln 2 / 2`, and the Taylor series of `e^t` to `t^14/14!`
/// (truncation below 4e-18 relative). Accurate to a few ulp.
fn portable_exp(x: f64) -> f64 {
    const INVERSE_FACTORIALS: [f64; 15] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
        1.0 / 6_227_020_800.0,
        1.0 / 87_178_291_200.0,
    ];
    debug_assert!(x > -708.0 && x < 709.0, "portable_exp({x}) out of range");
    let y = x * std::f64::consts::LOG2_E;
    let k = (if y < 0.0 { y - 0.5 } else { y + 0.5 }) as i64;
    let kf = k as f64;
    let t = (x - kf * LN2_HI) - kf * LN2_LO;
    let mut series = INVERSE_FACTORIALS[14];
    for c in INVERSE_FACTORIALS[..14].iter().rev() {
        series = series * t + c;
    }
    series * f64::from_bits(((k + 1023) as u64) << 52)
}

/// `ln(y)` for positive normal `y`, from `+ − × ÷` only (so the same on every
/// platform): `y = 2^k m` with `m` in `[√½, √2]`, and `ln m = 2 atanh(s)`,
/// `s = (m - 1)/(m + 1)`, `|s| ≤ 0.172`, by its series to `s^25` (truncation below
/// 1e-19 relative). Accurate to a few ulp.
fn portable_ln(y: f64) -> f64 {
    const INVERSE_ODD: [f64; 13] = [
        1.0,
        1.0 / 3.0,
        1.0 / 5.0,
        1.0 / 7.0,
        1.0 / 9.0,
        1.0 / 11.0,
        1.0 / 13.0,
        1.0 / 15.0,
        1.0 / 17.0,
        1.0 / 19.0,
        1.0 / 21.0,
        1.0 / 23.0,
        1.0 / 25.0,
    ];
    debug_assert!(y.is_normal() && y > 0.0, "portable_ln({y}) out of range");
    let bits = y.to_bits();
    let mut k = (bits >> 52) as i64 - 1023;
    let mut m = f64::from_bits(bits & ((1 << 52) - 1) | 1023 << 52);
    if m > std::f64::consts::SQRT_2 {
        m *= 0.5;
        k += 1;
    }
    // m - 1 is exact (Sterbenz), so s has full relative accuracy near m = 1.
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut series = INVERSE_ODD[12];
    for c in INVERSE_ODD[..12].iter().rev() {
        series = series * s2 + c;
    }
    let kf = k as f64;
    kf * LN2_HI + (kf * LN2_LO + 2.0 * s * series)
}

/// Mills' ratio `R(x) = ∫_x^∞ f / f(x)` for `x ≥ 3`, by Laplace's continued fraction
/// `1/(x + 1/(x + 2/(x + …)))` to depth 64 (converged to 1e-17 at x = 3.65).
fn mills_ratio(x: f64) -> f64 {
    let mut t = x;
    for k in (1..=64).rev() {
        t = x + k as f64 / t;
    }
    1.0 / t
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
    /// block). Symmetric in the two tags by construction. Two Philox blocks on the
    /// common path (module docs).
    #[inline(always)]
    pub fn pair_normals(&self, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> [f64; 4] {
        let (lo, hi) = if tag_a < tag_b { (tag_a, tag_b) } else { (tag_b, tag_a) };
        self.normals4(Self::counter(step, stage, block, lo, hi))
    }

    /// One normal for the pair (tag_a, tag_b): the first of [`Rng::pair_normals`],
    /// from half of one Philox block on the common path.
    #[inline(always)]
    pub fn pair_normal(&self, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> f64 {
        let (lo, hi) = if tag_a < tag_b { (tag_a, tag_b) } else { (tag_b, tag_a) };
        let counter = Self::counter(step, stage, block, lo, hi);
        let w = self.block(counter);
        match ZIGGURAT.fast_path(Attempt::new(w[0], w[1])) {
            Some(x) => x,
            None => {
                let (low, high) = Self::split_counter(counter);
                self.finish_one(low, high)
            }
        }
    }

    /// Four normals for one particle, at (step, stage, block). Two Philox blocks on
    /// the common path.
    #[inline(always)]
    pub fn particle_normals(&self, step: u64, stage: u8, block: u8, tag: u32) -> [f64; 4] {
        self.normals4(Self::counter(step, stage, block, tag, u32::MAX))
    }

    /// Four uniform numbers in [0, 1) for one particle, at (step, stage, block).
    pub fn particle_uniforms(&self, step: u64, stage: u8, block: u8, tag: u32) -> [f64; 4] {
        self.block(Self::counter(step, stage, block, tag, u32::MAX))
            .map(uniform)
    }

    /// The four normals of the draw at `counter`: lanes from words 0–1 and 2–3 of the
    /// blocks at extra-block index 0 and 1.
    #[inline(always)]
    fn normals4(&self, counter: [u32; 4]) -> [f64; 4] {
        let attempts = self.attempts4(counter);
        let zig = &*ZIGGURAT;
        let mut out = [0.0; 4];
        let mut all_fast = true;
        for (x, attempt) in out.iter_mut().zip(attempts) {
            // Branch-free: compute every lane, test once.
            let (bound, scale) = zig.fast[attempt.layer];
            *x = attempt.signed(attempt.magnitude(scale));
            all_fast &= attempt.uniform < bound;
        }
        if all_fast {
            out
        } else {
            let (low, high) = Self::split_counter(counter);
            self.finish_four(low, high)
        }
    }

    /// The first attempts of the four lanes of the draw at `counter`.
    #[inline(always)]
    fn attempts4(&self, counter: [u32; 4]) -> [Attempt; 4] {
        let first = self.block(counter);
        let second = self.block(Self::extra_block(counter, SECOND_BLOCK));
        [
            Attempt::new(first[0], first[1]),
            Attempt::new(first[2], first[3]),
            Attempt::new(second[0], second[1]),
            Attempt::new(second[2], second[3]),
        ]
    }

    // The rare paths take only the counter, in two integer registers, and draw the
    // first block(s) again: handing them the counter array or the attempts made the hot
    // path build those in memory and read them back, a store-forwarding stall that cost
    // about as much as the ziggurat itself.

    /// `pair_normal` whose first attempt missed the fast path.
    #[cold]
    #[inline(never)]
    fn finish_one(&self, low: u64, high: u64) -> f64 {
        let counter = Self::join_counter(low, high);
        let w = self.block(counter);
        ZIGGURAT.finish(Attempt::new(w[0], w[1]), &mut RetryStream::new(self, counter))
    }

    /// `normals4` with a lane that missed the fast path: those lanes, in lane order,
    /// from one retry stream.
    #[cold]
    #[inline(never)]
    fn finish_four(&self, low: u64, high: u64) -> [f64; 4] {
        let counter = Self::join_counter(low, high);
        self.finish_attempts(counter, self.attempts4(counter))
    }

    /// `normals4` at `counter` from its first `attempts` (those of
    /// [`Rng::attempts4`], already drawn).
    fn finish_attempts(&self, counter: [u32; 4], attempts: [Attempt; 4]) -> [f64; 4] {
        let zig = &*ZIGGURAT;
        let mut retry = RetryStream::new(self, counter);
        let mut out = [0.0; 4];
        for (x, attempt) in out.iter_mut().zip(attempts) {
            *x = match zig.fast_path(attempt) {
                Some(x) => x,
                None => zig.finish(attempt, &mut retry),
            };
        }
        out
    }

    /// A counter as two u64: words 0 and 1, words 2 and 3.
    #[inline(always)]
    fn split_counter(counter: [u32; 4]) -> (u64, u64) {
        (
            counter[0] as u64 | (counter[1] as u64) << 32,
            counter[2] as u64 | (counter[3] as u64) << 32,
        )
    }

    #[inline(always)]
    fn join_counter(low: u64, high: u64) -> [u32; 4] {
        [low as u32, (low >> 32) as u32, high as u32, (high >> 32) as u32]
    }

    #[inline(always)]
    fn counter(step: u64, stage: u8, block: u8, a: u32, b: u32) -> [u32; 4] {
        // Module docs: 40 bits of step, 8 of stage, 8 of block; extra-block index 0.
        let word1 = ((step >> 32) as u32 & 0xFF) << 16 | (stage as u32) << 8 | block as u32;
        [step as u32, word1, a, b]
    }

    /// The block at extra-block index `extra` of the draw at `counter`.
    #[inline(always)]
    fn extra_block(counter: [u32; 4], extra: u32) -> [u32; 4] {
        [counter[0], counter[1] | extra << 24, counter[2], counter[3]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `P(|X| > 3)` and `P(|X| > 4)` of a standard normal, `erfc(3/√2)` and
    /// `erfc(4/√2)` (mpmath, 30 digits).
    const P_ABOVE_3: f64 = 2.699_796_063_260_189e-3;
    const P_ABOVE_4: f64 = 6.334_248_366_623_984e-5;

    /// The normal density.
    fn density(x: f64) -> f64 {
        (-0.5 * x * x).exp() / (2.0 * std::f64::consts::PI).sqrt()
    }

    /// `Φ(x)`, by `1/2 + φ(x) Σ_n x^{2n+1} / (2n+1)!!` (terms of one sign: 1e-16
    /// absolute accuracy; std has no erf).
    fn normal_cdf(x: f64) -> f64 {
        let (mut term, mut sum, mut n) = (x, x, 1.0);
        while term.abs() > 1e-17 * sum.abs() {
            term *= x * x / (2.0 * n + 1.0);
            sum += term;
            n += 1.0;
        }
        0.5 + density(x) * sum
    }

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
        assert_eq!(rng.pair_normal(7, 0, 0, 3, 9), rng.pair_normal(7, 0, 0, 9, 3));
        assert_ne!(rng.pair_normals(7, 0, 0, 3, 9), rng.pair_normals(8, 0, 0, 3, 9));
        assert_ne!(
            Rng::new(42, Stream::PairNoise).block([1, 2, 3, 4]),
            Rng::new(42, Stream::InitialVelocities).block([1, 2, 3, 4])
        );
    }

    /// `pair_normal` is `pair_normals[0]` bit for bit, on the rare paths too (lane 0
    /// reads the retry stream first), and both are symmetric in the tags.
    #[test]
    fn pair_normal_is_the_first_of_pair_normals() {
        let rng = Rng::new(42, Stream::PairNoise);
        let (mut slow, mut tail) = (0, 0);
        for t in 0..1u32 << 17 {
            let (step, a, b) = (t as u64 >> 5, t & 31, 40 + t % 7);
            let one = rng.pair_normal(step, 1, 2, a, b);
            let four = rng.pair_normals(step, 1, 2, b, a);
            assert_eq!(one.to_bits(), four[0].to_bits(), "step {step}, tags {a} {b}");
            let w = rng.block(Rng::counter(step, 1, 2, a, b));
            let attempt = Attempt::new(w[0], w[1]);
            if ZIGGURAT.fast_path(attempt).is_none() {
                slow += 1;
                tail += (attempt.layer == 0) as u32;
            }
        }
        // About 1.5% of 2^17 first attempts miss the fast path, 1/256 of those in the base.
        assert!(
            slow > 1500 && tail > 3,
            "rare paths not exercised: {slow} slow, {tail} tail"
        );
    }

    /// Known answers, bit for bit, through each path: the fast path (step 0), a wedge
    /// accepted (21), a wedge rejected and a new attempt (208), the tail (1446). Any
    /// platform or compiler that gives other bits breaks the promise of the module
    /// docs, and this test.
    #[test]
    fn normals_are_the_same_bits_everywhere() {
        let rng = Rng::new(42, Stream::PairNoise);
        for (step, bits) in [
            (0, 0x3fd1_5e58_b1a1_9d01u64),
            (21, 0xbfc1_01f6_2d36_7db9),
            (208, 0xbfc9_093e_b744_c195),
            (1446, 0x400e_cf96_fb00_a4df),
        ] {
            assert_eq!(rng.pair_normal(step, 0, 0, 1, 2).to_bits(), bits, "step {step}");
        }
        assert_eq!(
            rng.pair_normals(1446, 0, 0, 2, 1).map(f64::to_bits),
            [
                0x400e_cf96_fb00_a4df,
                0xbff5_01ab_a461_968e,
                0x3ff0_b98b_181d_bc57,
                0xbff0_7b5a_cc1f_c1b2
            ]
        );
        assert_eq!(
            rng.particle_normals(3, 1, 0, 77).map(f64::to_bits),
            [
                0xbfe0_2d61_61a1_dc26,
                0xbfe6_4ce0_119f_1c75,
                0xbfeb_6eac_7c48_65f6,
                0xbff9_0e2e_14e9_ed0b
            ]
        );
    }

    /// The tables satisfy the equations of the module docs.
    #[test]
    fn ziggurat_tables_satisfy_their_defining_equations() {
        let z = &*ZIGGURAT;
        let (x, f, v) = (&z.x, &z.f, z.area);
        // v at the exact 256-layer root r (mpmath, 50 digits, rounded): tests exp, Mills' ratio
        // and r together.
        assert!(
            (v - 4.928_673_233_974_655e-3).abs() <= 4.0 * f64::EPSILON * v,
            "v = {v:e}"
        );
        assert_eq!(x[1], ZIGGURAT_R);
        // The base: rectangle plus tail, and its pseudo-width.
        let tail = ((1.0 - normal_cdf(x[1])) * (2.0 * std::f64::consts::PI).sqrt()).abs();
        assert!((x[1] * f[1] + tail - v).abs() < 1e-12 * v, "base area");
        assert!((x[0] * f[1] - v).abs() < 1e-15 * v);
        assert_eq!((f[0], f[LAYERS], x[LAYERS]), (0.0, 1.0, 0.0));
        for i in 1..LAYERS {
            // Each edge is on the curve (libm exp, independent of the tables' own) ...
            assert!((f[i] - (-0.5 * x[i] * x[i]).exp()).abs() < 1e-15, "f_{i}");
            // ... the edges go up, and every layer has area v: the top one too, that
            // is x_N = 0 closes the ziggurat for this r.
            assert!(x[i + 1] < x[i] && f[i + 1] > f[i]);
            let area = x[i] * ((-0.5 * x[i + 1] * x[i + 1]).exp() - (-0.5 * x[i] * x[i]).exp());
            assert!((area - v).abs() < 1e-12 * v, "layer {i}: area {area:e} against {v:e}");
        }
        let top = f[LAYERS - 1] + v / x[LAYERS - 1];
        assert!((top - 1.0).abs() < 1e-13, "the top layer does not close: {top}");
        // The fast path takes the m below k_i: exactly those whose x = m x_i 2^-53 is
        // at most x_{i+1}, and k_i = floor(2^53 x_{i+1} / x_i) but for rounding.
        for i in 0..LAYERS {
            let (bound, scale) = z.fast[i];
            assert_eq!(scale, x[i] / TWO_POW_53);
            assert!(bound >= 1 && (bound - 1) as f64 * scale <= x[i + 1], "layer {i}");
            assert!(bound as f64 * scale > x[i + 1], "layer {i}");
            assert!((bound as f64 - TWO_POW_53 * x[i + 1] / x[i]).abs() <= 2.0, "layer {i}");
        }
        // The fast path's share of attempts (module docs): 98.5%.
        let fast: f64 = (0..LAYERS).map(|i| z.fast[i].0 as f64 / TWO_POW_53).sum::<f64>() / LAYERS as f64;
        assert!((fast - 0.985_08).abs() < 1e-5, "fast path {fast}");
    }

    #[test]
    fn portable_exp_and_ln_agree_with_libm() {
        let ulp = f64::EPSILON;
        for k in 0..=100_000 {
            // exp on [-40, 0], the range the sampler uses.
            let x = -40.0 * k as f64 / 100_000.0;
            let (mine, libm) = (portable_exp(x), x.exp());
            assert!((mine - libm).abs() <= 2.0 * ulp * libm, "exp({x}): {mine:e} {libm:e}");
            // ln on (2^-53, 1], the range of the uniforms and the tables, and above 1.
            let y = 2f64.powf(-53.0 * k as f64 / 100_000.0) * if k % 2 == 0 { 1.0 } else { 1.7 };
            let (mine, libm) = (portable_ln(y), y.ln());
            assert!(
                (mine - libm).abs() <= 2.0 * ulp * libm.abs().max(1e-300),
                "ln({y}): {mine:e} {libm:e}"
            );
        }
        for y in [1.0, 1.0 - 1e-12, 1.0 + 1e-12, 0.5, 2.0] {
            assert!((portable_ln(y) - y.ln()).abs() <= 2.0 * ulp * y.ln().abs());
        }
        assert_eq!(portable_exp(0.0), 1.0);
        assert_eq!(portable_ln(1.0), 0.0);
        // Mills' ratio against mpmath (30 digits, rounded).
        for (x, want) in [
            (3.0, 0.304_590_298_710_103_3),
            (ZIGGURAT_R, 0.256_605_074_163_907_1),
            (4.0, 0.236_652_382_913_560_7),
            (6.0, 0.162_377_660_896_867_45),
            (10.0, 0.099_028_596_471_731_91),
        ] {
            let got = mills_ratio(x);
            assert!((got - want).abs() <= 4.0 * ulp * want, "R({x}) = {got} against {want}");
        }
    }

    /// Mean, variance, fourth moment, `P(|x| > 3)` and `P(|x| > 4)`, each within 4
    /// standard errors of the exact value; a chi-square of 82 bins (width 0.1 on
    /// [-4, 4], and the two tails) within 4 standard deviations of its mean; and a
    /// Kolmogorov–Smirnov test of the first 2^20 against Φ, `√n D < 2.28`
    /// (`P(√n D > 2.28) ≈ 2 exp(-2 · 2.28²) = 6e-5`, the two-sided 4σ tail).
    fn check_standard_normal(label: &str, x: &[f64]) {
        let n = x.len() as f64;
        let moment = |p: i32| x.iter().map(|v| v.powi(p)).sum::<f64>() / n;
        let (m1, m2, m4) = (moment(1), moment(2), moment(4));
        eprintln!("{label}: n = {n}, mean {m1:.5} (4 se {:.5}), variance {m2:.5} (4 se {:.5}), fourth moment {m4:.4} (4 se {:.4})", 4.0 / n.sqrt(), 4.0 * (2.0 / n).sqrt(), 4.0 * (96.0 / n).sqrt());
        assert!(m1.abs() < 4.0 / n.sqrt(), "{label}: mean {m1}");
        // Var(x²) = 2, Var(x⁴) = 105 - 9 = 96.
        assert!((m2 - 1.0).abs() < 4.0 * (2.0 / n).sqrt(), "{label}: variance {m2}");
        assert!(
            (m4 - 3.0).abs() < 4.0 * (96.0 / n).sqrt(),
            "{label}: fourth moment {m4}"
        );
        for (t, p) in [(3.0, P_ABOVE_3), (4.0, P_ABOVE_4)] {
            let q = x.iter().filter(|v| v.abs() > t).count() as f64 / n;
            let se = (p * (1.0 - p) / n).sqrt();
            eprintln!(
                "{label}: P(|x| > {t}) = {q:.4e} against {p:.4e}, ({:+.2} se)",
                (q - p) / se
            );
            assert!(
                (q - p).abs() < 4.0 * se,
                "{label}: P(|x| > {t}) = {q:e} against {p:e} ± {se:e}"
            );
        }
        let bins = 82;
        let mut counts = vec![0.0; bins];
        for &v in x {
            let k = ((v + 4.0) * 10.0).floor() + 1.0;
            counts[k.clamp(0.0, (bins - 1) as f64) as usize] += 1.0;
        }
        let edge = |k: usize| -4.0 + 0.1 * k as f64;
        let chi2: f64 = (0..bins)
            .map(|k| {
                let p = match k {
                    0 => 0.5 * P_ABOVE_4,
                    k if k == bins - 1 => 0.5 * P_ABOVE_4,
                    k => normal_cdf(edge(k)) - normal_cdf(edge(k - 1)),
                };
                (counts[k] - n * p).powi(2) / (n * p)
            })
            .sum();
        let dof = (bins - 1) as f64;
        eprintln!(
            "{label}: chi-square {chi2:.1} for {dof} degrees of freedom (bound {:.1})",
            dof + 4.0 * (2.0 * dof).sqrt()
        );
        assert!(
            chi2 < dof + 4.0 * (2.0 * dof).sqrt(),
            "{label}: chi-square {chi2} for {dof} dof"
        );
        let mut sorted = x[..1 << 20].to_vec();
        sorted.sort_unstable_by(f64::total_cmp);
        let m = sorted.len() as f64;
        let d = sorted
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                let c = normal_cdf(v);
                (c - i as f64 / m).max((i + 1) as f64 / m - c)
            })
            .fold(0.0, f64::max);
        eprintln!(
            "{label}: Kolmogorov-Smirnov sqrt(n) D = {:.3} (bound 2.28)",
            m.sqrt() * d
        );
        assert!(
            m.sqrt() * d < 2.28,
            "{label}: Kolmogorov-Smirnov sqrt(n) D = {}",
            m.sqrt() * d
        );
    }

    const SAMPLES: u32 = 1 << 22;

    #[test]
    fn pair_normal_is_a_standard_normal() {
        let rng = Rng::new(2024, Stream::PairNoise);
        let x: Vec<f64> = (0..SAMPLES)
            .map(|t| rng.pair_normal(t as u64 >> 12, 0, 0, t & 4095, 5000 + (t >> 12) % 3))
            .collect();
        check_standard_normal("pair_normal", &x);
    }

    #[test]
    fn pair_normals_are_standard_normals() {
        let rng = Rng::new(7, Stream::PairNoise);
        let x: Vec<f64> = (0..SAMPLES / 4)
            .flat_map(|t| rng.pair_normals(3, 1, 0, t, t + 1 + t % 5))
            .collect();
        check_standard_normal("pair_normals", &x);
    }

    #[test]
    fn particle_normals_are_standard_normals() {
        let rng = Rng::new(11, Stream::InitialVelocities);
        let x: Vec<f64> = (0..SAMPLES / 4)
            .flat_map(|t| rng.particle_normals(t as u64 >> 10, 0, 0, t & 1023))
            .collect();
        check_standard_normal("particle_normals", &x);
    }

    /// The tail sampler alone (it is reached by 1 attempt in 3900): Kolmogorov–Smirnov
    /// against `P(X ≤ x | X > r) = 1 - exp(-(x² - r²)/2) R(x)/R(r)`, and the mean
    /// `E[X | X > r] = 1/R(r)` within 4 standard errors.
    #[test]
    fn tail_is_the_normal_beyond_r() {
        let rng = Rng::new(3, Stream::PairNoise);
        let z = &*ZIGGURAT;
        let r = z.x[1];
        let mut x: Vec<f64> = (0..1u32 << 18)
            .map(|t| z.tail(&mut RetryStream::new(&rng, Rng::counter(t as u64, 0, 0, 0, 1))))
            .collect();
        let n = x.len() as f64;
        let mean = x.iter().sum::<f64>() / n;
        let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let want = 1.0 / mills_ratio(r);
        eprintln!("tail: mean {mean:.6} against {want:.6} ± {:.6}", sd / n.sqrt());
        assert!(
            (mean - want).abs() < 4.0 * sd / n.sqrt(),
            "tail mean {mean} against {want}"
        );
        x.sort_unstable_by(f64::total_cmp);
        assert!(x[0] >= r);
        let cdf = |v: f64| 1.0 - (-0.5 * (v * v - r * r)).exp() * mills_ratio(v) / mills_ratio(r);
        let d = x
            .iter()
            .enumerate()
            .map(|(i, &v)| (cdf(v) - i as f64 / n).max((i + 1) as f64 / n - cdf(v)))
            .fold(0.0, f64::max);
        eprintln!("tail: Kolmogorov-Smirnov sqrt(n) D = {:.3} (bound 2.28)", n.sqrt() * d);
        assert!(n.sqrt() * d < 2.28, "tail: sqrt(n) D = {}", n.sqrt() * d);
    }

    /// The correlation coefficients of `x, y` and of `x², y²` (a dependence of the
    /// magnitudes, which the sign bit would hide from the first), both within 4
    /// standard errors `1/√n` of zero.
    fn check_uncorrelated(label: &str, xy: impl Iterator<Item = (f64, f64)>) {
        let (mut n, mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0, 0.0);
        let (mut sx2, mut sy2, mut sx2y2, mut sx4, mut sy4) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (x, y) in xy {
            let (x2, y2) = (x * x, y * y);
            n += 1.0;
            sxy += x * y;
            sxx += x2;
            syy += y2;
            sx2 += x2;
            sy2 += y2;
            sx2y2 += x2 * y2;
            sx4 += x2 * x2;
            sy4 += y2 * y2;
        }
        let linear = sxy / (sxx * syy).sqrt();
        let (mx2, my2) = (sx2 / n, sy2 / n);
        let squares = (sx2y2 / n - mx2 * my2) / ((sx4 / n - mx2 * mx2) * (sy4 / n - my2 * my2)).sqrt();
        let bound = 4.0 / n.sqrt();
        eprintln!("{label}: correlation {linear:+.5}, of squares {squares:+.5} (bound {bound:.5})");
        assert!(linear.abs() < bound, "{label}: correlation {linear}");
        assert!(squares.abs() < bound, "{label}: correlation of squares {squares}");
    }

    #[test]
    fn normals_are_uncorrelated() {
        let rng = Rng::new(99, Stream::PairNoise);
        let n = 1u32 << 20;
        let four: Vec<[f64; 4]> = (0..n).map(|t| rng.pair_normals(t as u64, 0, 0, 1, 2)).collect();
        let particle: Vec<[f64; 4]> = (0..n).map(|t| rng.particle_normals(5, 0, 0, t)).collect();
        for (a, b) in [(0, 1), (1, 2), (2, 3), (0, 2), (0, 3), (1, 3)] {
            check_uncorrelated(
                &format!("pair_normals lanes {a}, {b}"),
                four.iter().map(|x| (x[a], x[b])),
            );
            check_uncorrelated(
                &format!("particle_normals lanes {a}, {b}"),
                particle.iter().map(|x| (x[a], x[b])),
            );
        }
        // Two draws of pair_normal, as (step, stage, block, tag_a, tag_b), for sample t.
        type Counters = fn(u64) -> [(u64, u8, u8, u32, u32); 2];
        let cases: [(&str, Counters); 5] = [
            ("pair_normal, successive steps", |t| {
                [(2 * t, 0, 0, 4, 8), (2 * t + 1, 0, 0, 4, 8)]
            }),
            ("pair_normal, a shared particle", |t| [(t, 0, 0, 4, 8), (t, 0, 0, 4, 9)]),
            ("pair_normal, disjoint pairs", |t| [(t, 0, 0, 4, 8), (t, 0, 0, 5, 9)]),
            ("pair_normal, successive stages", |t| [(t, 0, 0, 4, 8), (t, 1, 0, 4, 8)]),
            ("pair_normal, successive blocks", |t| [(t, 0, 0, 4, 8), (t, 0, 1, 4, 8)]),
        ];
        for (label, counters) in cases {
            let draw = |(step, stage, block, a, b)| rng.pair_normal(step, stage, block, a, b);
            check_uncorrelated(
                label,
                (0..n as u64).map(|t| {
                    let [first, second] = counters(t);
                    (draw(first), draw(second))
                }),
            );
        }
    }
}
