//! Standard normals: the ziggurat of `fpmd_core::rng` against the Box–Muller
//! transform it replaced (inlined here, as it was: one Philox block per call, `ln`,
//! `sqrt` and `cos`, or `sin_cos` for two normals).
//!
//! ```sh
//! cargo bench -p fpmd-core --bench normals -- --warm-up-time 1 --measurement-time 3
//! ```
//!
//! Throughputs are per normal: 4096 calls of the one-normal functions, 4096 × 4
//! normals of the four-normal ones, over distinct pairs as in a force loop.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fpmd_core::rng::{uniform, uniform_open0, Rng, Stream};
use std::hint::black_box;

const CALLS: u32 = 4096;

/// The old `Rng::pair_normal`: `sqrt(-2 ln u) cos(2π v)` from the first two words of
/// the block at the counter the old `Rng::counter` gave.
fn box_muller_pair_normal(rng: &Rng, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> f64 {
    let w = rng.block(old_counter(step, stage, block, tag_a, tag_b));
    (-2.0 * uniform_open0(w[0]).ln()).sqrt() * (std::f64::consts::TAU * uniform(w[1])).cos()
}

/// The old `Rng::pair_normals`: two Box–Muller pairs from one block.
fn box_muller_pair_normals(rng: &Rng, step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> [f64; 4] {
    let w = rng.block(old_counter(step, stage, block, tag_a, tag_b));
    let pair = |u: u32, v: u32| {
        let r = (-2.0 * uniform_open0(u).ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * uniform(v)).sin_cos();
        (r * c, r * s)
    };
    let (a0, a1) = pair(w[0], w[1]);
    let (b0, b1) = pair(w[2], w[3]);
    [a0, a1, b0, b1]
}

fn old_counter(step: u64, stage: u8, block: u8, tag_a: u32, tag_b: u32) -> [u32; 4] {
    let (lo, hi) = if tag_a < tag_b { (tag_a, tag_b) } else { (tag_b, tag_a) };
    let word1 = ((step >> 32) as u32 & 0xFFFF) << 16 | (stage as u32) << 8 | block as u32;
    [step as u32, word1, lo, hi]
}

fn bench_normals(c: &mut Criterion) {
    let rng = Rng::new(1, Stream::PairNoise);
    let mut group = c.benchmark_group("normals");
    group.throughput(Throughput::Elements(CALLS as u64));
    group.bench_function("pair_normal", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..CALLS {
                acc += rng.pair_normal(black_box(123), 0, 0, k, k + 17);
            }
            black_box(acc)
        })
    });
    group.bench_function("box_muller_pair_normal", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..CALLS {
                acc += box_muller_pair_normal(&rng, black_box(123), 0, 0, k, k + 17);
            }
            black_box(acc)
        })
    });
    group.throughput(Throughput::Elements(4 * CALLS as u64));
    group.bench_function("pair_normals", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..CALLS {
                let x = rng.pair_normals(black_box(123), 0, 0, k, k + 17);
                acc += x[0] + x[1] + x[2] + x[3];
            }
            black_box(acc)
        })
    });
    group.bench_function("box_muller_pair_normals", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..CALLS {
                let x = box_muller_pair_normals(&rng, black_box(123), 0, 0, k, k + 17);
                acc += x[0] + x[1] + x[2] + x[3];
            }
            black_box(acc)
        })
    });
    group.bench_function("particle_normals", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..CALLS {
                let x = rng.particle_normals(black_box(123), 0, 0, k);
                acc += x[0] + x[1] + x[2] + x[3];
            }
            black_box(acc)
        })
    });
    group.finish();
}

criterion_group!(benches, bench_normals);
criterion_main!(benches);
